"""Rollout evaluations as Ray tasks: `modsyn train --ray local|ADDRESS` spreads each batch's IK over a cluster.

Each task evaluates a chunk of (arrangement, task, torque) triples with its own evaluator stack and returns only
what training needs (reached, joint angles at the first target), so nothing large travels back. `submit` returns
at once: the trainer stores and learns from the batch before while the cluster evaluates this one. The geometry
inputs of the episodes the trainer stores (`env.episode_geometry`) go the same way, ahead of the next batch's
evaluations, and come back while the trainer learns."""
from __future__ import annotations

import numpy as np


def _geometry_chunk(kits, tables, seqs, targets, n_max: int, form):
    from .env import episode_geometry
    return episode_geometry(kits, tables, seqs, targets, n_max, form)


def _evaluate_chunk(triples, seed: int):
    from modsyn.registry import registry

    from .train import LocalEvaluator
    return LocalEvaluator(registry(), seed)(triples)


class RayEvaluator:
    def __init__(self, address: str, seed: int):
        try:
            import ray
        except ImportError:
            raise LookupError("--ray needs Ray: pip install 'modsyn[ray]'") from None
        self.ray, self.seed = ray, seed
        if not ray.is_initialized():
            ray.init(address=None if address == "local" else address, include_dashboard=False,
                     log_to_driver=False)
        self.remote, self.remote_geometry = ray.remote(_evaluate_chunk), ray.remote(_geometry_chunk)
        self.workers = max(int(ray.cluster_resources().get("CPU", 1)), 1)

    def _chunks(self, n: int) -> list[np.ndarray]:
        """Indices of n items in one chunk per worker (fewer when there are fewer items)."""
        return [c for c in np.array_split(np.arange(n), min(self.workers, n)) if len(c)] if n else []

    def _collect(self, futures):
        return lambda: [r for part in self.ray.get(futures) for r in part]

    def submit(self, triples):
        return self._collect([self.remote.remote([triples[i] for i in c], self.seed)
                              for c in self._chunks(len(triples))])

    def submit_geometry(self, kits, tables, seqs, targets, n_max: int, form):
        """`env.episode_geometry` in chunks of episodes: each row's inputs depend on its own episode alone."""
        from dataclasses import fields

        from .features import KitArrays
        return self._collect([self.remote_geometry.remote(
            KitArrays(**{f.name: getattr(kits, f.name)[c] for f in fields(kits)}), None if tables is None else tables[c],
            [seqs[i] for i in c], np.asarray(targets)[c], n_max, form) for c in self._chunks(len(seqs))])

    def __call__(self, triples) -> list[tuple[bool, np.ndarray]]:
        return self.submit(triples)()
