"""Rollout evaluations as Ray tasks: `modsyn train --ray local|ADDRESS` spreads each batch's IK over a cluster.

Each task evaluates a chunk of (arrangement, task, torque) triples with its own evaluator stack and returns only
what training needs (reached, joint angles at the first target), so nothing large travels back. `submit` returns
at once: the trainer stores and learns from the batch before while the cluster evaluates this one."""
from __future__ import annotations

import numpy as np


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
        self.remote = ray.remote(_evaluate_chunk)
        self.workers = max(int(ray.cluster_resources().get("CPU", 1)), 1)

    def submit(self, triples):
        if not triples:
            return lambda: []
        chunks = np.array_split(np.arange(len(triples)), min(self.workers, len(triples)))
        futures = [self.remote.remote([triples[i] for i in c], self.seed) for c in chunks if len(c)]
        return lambda: [r for part in self.ray.get(futures) for r in part]

    def __call__(self, triples) -> list[tuple[bool, np.ndarray]]:
        return self.submit(triples)()
