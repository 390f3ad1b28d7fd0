"""One run, in a worker process or a Ray task: search one task with one method, return the run record.

A worker searches one run at a time with one thread, after an untimed warm-up (imports, network weights, compiled
CasADi functions) for each method it meets, so the time to first is search time alone.
"""
from __future__ import annotations

import os
import platform
import socket
import sys
import time
from pathlib import Path

import numpy as np

from ..search import Budget

# per worker process: heuristics by (set, heuristic), and the (set, method) pairs warmed up
_worker: dict = {"heuristics": {}, "warm": set()}


def init_worker() -> None:
    """The process-pool initializer: one thread per run, and no worker outliving its driver."""
    # one core per run: concurrent runs must not fight over cores, and every method gets the same share
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = "1"
    # a worker outliving a killed driver would go on using a core and skew the timings of the resumed benchmark
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal
            ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _processor() -> str:
    name = platform.processor()
    if name and name not in ("x86_64", "aarch64", "arm64", "i386"):
        return name
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return name or "unknown"


def machine_info() -> dict:
    gpus = Path("/proc/driver/nvidia/gpus")
    gpu = "present" if gpus.is_dir() and any(gpus.iterdir()) else "none"
    return {"host": socket.gethostname(), "cpus": os.cpu_count(), "processor": _processor(),
            "platform_processor": platform.processor(), "python": platform.python_version(), "gpu": gpu}


def _option_value(text: str):
    """A method's heuristic option as the command line reads one: JSON where it parses, else the text."""
    import json
    try:
        return json.loads(text)
    except ValueError:
        return text


def _warm_up(ms, stack, heuristic, task) -> float:
    """Load imports, network weights and compiled CasADi functions outside the budget, so that the first run of
    each worker process is timed like the others; returns the seconds it took."""
    from ..arrangement import Arrangement, random_arrangement
    t0 = time.perf_counter()
    try:
        warm = random_arrangement(ms, np.random.default_rng(0), 7)
    except ValueError:  # a catalogue without 7-joint arms
        warm = random_arrangement(ms, np.random.default_rng(0))
    stack.evaluate(warm, task)
    if heuristic is not None:
        root = Arrangement(ms)
        heuristic.score(root, root.children(), task)
    return time.perf_counter() - t0


def run_one(spec: dict) -> dict:
    """Search one task with one method; returns the run record (the driver writes it)."""
    from .. import __version__
    from ..evaluation import EvaluatorStack, default_evaluators
    from ..registry import registry
    from ..search import search
    from ..task import Task

    reg = registry()
    ms = reg.module_set(spec["set"])
    task = Task.from_dict(spec["task_dict"])
    given = spec.get("evaluator_options", {})  # `--option`s, as text: each evaluator takes those it declares
    stack = EvaluatorStack([
        reg.create("evaluators", n, **reg.options("evaluators", n, reg.declared("evaluators", n, given), text=True))
        for n in default_evaluators(ms, task)])
    heuristic = None
    if spec["heuristic"]:
        # kept per process: a learned heuristic loads its network once, not once per run
        options = spec.get("heuristic_options", {})
        key = (spec["set"], spec["method"])
        heuristic = _worker["heuristics"].get(key) or reg.heuristic(
            spec["heuristic"], **{k: _option_value(v) for k, v in options.items()})
        _worker["heuristics"][key] = heuristic
    # typed by the searcher's option table from their text, as `--searcher-option` is
    searcher = reg.searcher(spec["searcher"], **reg.options("searchers", spec["searcher"],
                                                            spec.get("searcher_options", {}), text=True))
    warm_key = (spec["set"], spec["method"])
    warmup = 0.0
    if warm_key not in _worker["warm"]:
        warmup = _warm_up(ms, stack, heuristic, task)
        _worker["warm"].add(warm_key)
    b = spec["budget"]
    result = search(task, ms, searcher, stack, heuristic, Budget(b["seconds"], b["evaluations"], b.get("first", False)),
                    spec["seed"])
    record = {k: v for k, v in spec.items() if k != "task_dict"}
    first, last = result.first_feasible, (result.history[-1] if result.history else None)
    record.update({
        "task_name": task.name, "targets": len(task.targets), "obstacles": len(task.obstacles),
        "evaluators": list(stack.names),
        **result.summary(),
        "found": result.feasible,
        # the events with their arrangements, where the summary has the figures alone
        "first": None if first is None else first.to_dict(),
        "best": None if last is None else last.to_dict(),
        "best_infeasible": None if result.best_infeasible is None else {
            "arrangement": list(result.best_infeasible.arrangement.names), "cost": result.best_infeasible.cost,
            "targets_reached": result.best_infeasible.n_reached},
        "warmup_seconds": warmup, "machine": machine_info(), "pid": os.getpid(), "modsyn": __version__,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    })
    return record
