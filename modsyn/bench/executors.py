"""Where runs execute: a pool of local worker processes, or Ray tasks. Each executor is a generator of
`(spec, record, error)` as runs finish, in any order; closing it early cancels what has not finished.

With Ray (`--ray ADDRESS`, `pip install 'modsyn[ray]'`) each run is a task of one CPU. Runs carry their task as data
and return their record to the driver, so nodes need no shared file system, but they do need modsyn and the same
plugins installed (plugins are found through entry points, which shipping source with a runtime_env would not
register). `--ray local` starts a cluster on this machine.
"""
from __future__ import annotations

import os
from typing import Iterator

from .plan import BenchError
from .run import init_worker, run_one

Results = Iterator[tuple[dict, "dict | None", "str | None"]]


def pool_results(todo: list[dict], workers: int) -> Results:
    import concurrent.futures as cf
    import multiprocessing as mp
    # spawn: each worker starts clean and builds its own registry, whatever the driver has imported (fork after
    # torch or CasADi threads have started is not safe)
    pool = cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))), mp_context=mp.get_context("spawn"),
                                  initializer=init_worker)
    futures = {pool.submit(run_one, s): s for s in todo}
    completed = False
    try:
        for fut in cf.as_completed(futures):
            spec = futures[fut]
            try:
                yield spec, fut.result(), None
            except Exception as e:  # a failing run must not lose the others' hours of work
                yield spec, None, f"{type(e).__name__}: {e}"
        completed = True
    finally:
        # interrupted: do not wait out runs whose results nobody will write
        pool.shutdown(wait=completed, cancel_futures=True)


def ray_results(todo: list[dict], address: str, workers: int | None) -> Results:
    try:
        import ray
    except ImportError:
        raise BenchError("--ray needs the ray package: pip install 'modsyn[ray]'") from None
    started = False
    if not ray.is_initialized():
        kwargs = {"log_to_driver": False, "include_dashboard": False, "logging_level": "warning"}
        if address == "local":
            ray.init(num_cpus=workers or os.cpu_count(), **kwargs)
        else:
            ray.init(address=address, **kwargs)
        started = True
    try:
        # a run that crashes its worker is reported, not silently redone with a fresh budget
        remote = ray.remote(num_cpus=1, max_retries=0)(run_one)
        refs = {remote.remote(s): s for s in todo}
        try:
            yield from _ray_wait(ray, refs)
        finally:
            for ref in refs:  # left only when interrupted
                ray.cancel(ref, force=True)
    finally:
        if started:
            ray.shutdown()


def _ray_wait(ray, refs: dict) -> Results:
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1)
        for ref in ready:
            spec = refs.pop(ref)
            try:
                record = ray.get(ref)
            except Exception as e:
                msg = str(e).strip().splitlines()
                yield spec, None, f"{type(e).__name__}: {msg[-1] if msg else ''}"
            else:
                yield spec, record, None
