"""The benchmark driver: plan the runs, do those not yet on disk, write each as it finishes, rebuild the report."""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from ..search import Budget
from .executors import pool_results, ray_results
from .plan import DEFAULT_SECONDS, DEFAULT_SETS, BenchError, plan, split_list
from .report import build_report
from .store import bad_run_message, run_path, split_done, write_run


@dataclass
class BenchSummary:
    total: int
    skipped: int
    ran: int
    failures: list[tuple[str, str]]
    notes: list[str]
    report: dict


def _label(spec: dict) -> str:
    return f"{spec['set']} {spec['method']} {spec['task']}"


def run_benchmark(out: str | Path, task_files: Sequence[str | Path], set_names: Sequence[str] = (),
                  methods: Sequence[str] = (), budget: Budget | None = None, seed: int = 0,
                  workers: int | None = None, ray_address: str | None = None, progress: bool = True,
                  registry=None, log=None, evaluator_options: dict | None = None) -> BenchSummary:
    """Run what is not yet in OUT, then rebuild the report. `workers` processes (default: one per core) or Ray.
    `log(message)` gets the notes and warnings, one line each (default: stderr). `evaluator_options` (name: text)
    go to every run's evaluators that declare them, as `modsyn search --option` does."""
    from tqdm import tqdm
    if registry is None:
        from ..registry import registry as get_registry
        registry = get_registry()
    out = Path(out)
    say = log or (lambda m: print(m, file=sys.stderr))
    budget = budget or Budget(seconds=DEFAULT_SECONDS)
    set_names = split_list(set_names) or DEFAULT_SETS
    methods = split_list(methods)
    if workers is not None and workers < 1:
        raise BenchError(f"--workers must be >= 1, got {workers}")
    if ray_address and workers is not None and ray_address != "local":
        raise BenchError("--workers sizes the local process pool or a `--ray local` cluster; a Ray cluster at an "
                         "address has its own CPUs")
    specs, notes = plan(registry, task_files, set_names, methods, budget, seed, evaluator_options or {})
    if not specs:
        raise BenchError("nothing to run: no method is available for the chosen module sets")
    done, todo, bad = split_done(out, specs)
    planned = {run_path(out, s) for s in todo}
    for path, why in bad.items():
        say(bad_run_message(path, why, redone=path in planned))
    cores = os.cpu_count() or 1
    n_workers = workers or cores
    if not ray_address and n_workers > cores:
        notes.append(f"{workers} workers on {cores} cores: concurrent runs share cores, so their times are not "
                     f"comparable with runs that had a core each")
    for note in notes:
        say(f"note: {note}")
    executor = (f"ray ({ray_address})" if ray_address
                else f"{n_workers} worker process{'es' if n_workers != 1 else ''}")
    failures = []
    if todo:
        results = ray_results(todo, ray_address, workers) if ray_address else pool_results(todo, n_workers)
        bar = tqdm(total=len(specs), initial=len(done), unit="run", desc="bench", disable=not progress,
                   file=sys.stderr, dynamic_ncols=True)
        try:
            for spec, record, error in results:
                if error is None:
                    record["executor"] = executor
                    write_run(out, record)
                    bar.set_postfix_str(f"{_label(spec)}: {'found' if record['found'] else 'none found'}")
                else:
                    failures.append((_label(spec), error))
                    bar.write(f"run failed: {_label(spec)}: {error}", file=sys.stderr)
                bar.update()
        finally:
            results.close()
            bar.close()
            # whatever finished is reported, also when the benchmark is interrupted
            report = build_report(out, warn=None)  # the bad files are named above
    else:
        report = build_report(out, warn=None)  # the bad files are named above
    return BenchSummary(len(specs), len(done), len(todo) - len(failures), failures, notes, report)
