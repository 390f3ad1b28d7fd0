"""The comparison benchmark of the paper's Table 1 (section 3.4): every method on every task set, same budget.

A run is one (module set, method, task file) triple, searched once with `search()` under the same `Budget`. Runs are
independent, so they go to a pool of worker processes (or to Ray tasks); only the driver writes files, each finished
run atomically as `OUT/runs/<set>/<method>/<task>.json`, so a benchmark that was killed and is started again with the
same arguments finds its finished runs on disk and does only the others. The report (`runs.csv`, `table.md`,
`anytime.png`, `time_to_first.png`) is rebuilt from the run files alone after every invocation.

    from modsyn.bench import run_benchmark
    from modsyn.search import Budget
    run_benchmark("out", task_files=["tasks/set-000.json"], set_names=["hebi-11"], methods=["genetic"],
                  budget=Budget(seconds=10))

A method is `searcher+heuristic` (`best-first+dqn`) or a searcher that takes no heuristic (`genetic`). A worker process
searches one run at a time with one thread, after an untimed warm-up (imports, network weights, compiled CasADi
functions) for each method it meets, so the time to first is search time alone. The report covers every run file in OUT;
a directory holds runs of one budget and seed only.

With Ray (`--ray ADDRESS`, `pip install 'modsyn[ray]'`) each run is a task of one CPU. Runs carry their task as data
and return their record to the driver, so nodes need no shared file system, but they do need modsyn and the same
plugins installed (plugins are found through entry points, which shipping source with a runtime_env would not
register). `--ray local` starts a cluster on this machine.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import platform
import socket
import statistics
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .files import json_default, write_atomic
from .search import Budget

BASELINE = "best-first+dqn"
# the protocol's methods, in the order the report lists them
PROTOCOL_METHODS = ["best-first+dqn", "best-first+ha-nlp", "genetic", "exhaustive", "best-first+none"]
DEFAULT_METHODS = {"hebi-11": PROTOCOL_METHODS, "hebi-16-torque": ["best-first+dqn", "genetic"]}
DEFAULT_SETS = ["hebi-11", "hebi-16-torque"]
DEFAULT_SECONDS = 300.0
PAPER_LABEL = "paper (i5 + GTX 1050, 5 min budget)"
# Table 1 of the paper: minutes to first (mean, std), evaluations to first, cost of first, best cost, not found of 50.
# Its best-first column is Ha et al.'s heuristic, which is `ha-nlp` here. The 11-module DQN's std (0.14) is in the
# Chinese half of the seed only; the English extraction of the table lost that column.
PAPER = {
    "hebi-11": {
        "best-first+dqn": (0.26, 0.14, 10.31, 0.57, 0.52, 1),
        "best-first+ha-nlp": (3.04, 1.00, 29.03, 0.59, 0.58, 16),
        "genetic": (0.64, 0.69, 138.12, 0.62, 0.53, 1),
    },
    "hebi-16-torque": {
        "best-first+dqn": (0.20, 0.38, 39.76, 0.63, 0.60, 1),
        "genetic": (3.08, 1.69, 311.41, 0.64, 0.63, 28),
    },
}
PAPER_SETS = 50
CSV_COLUMNS = ["set", "method", "task", "found", "first_seconds", "first_evaluations", "first_cost", "best_cost",
               "evaluations", "seconds", "stopped_by"]
TASK_SUFFIXES = (".json", ".yaml", ".yml")


class BenchError(ValueError):
    """A benchmark that cannot start as asked (the CLI shows it as one line)."""


# -- methods and runs ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Method:
    searcher: str
    heuristic: str | None

    @property
    def name(self) -> str:
        return self.searcher if self.heuristic is None else f"{self.searcher}+{self.heuristic}"

    @classmethod
    def parse(cls, text: str) -> "Method":
        parts = text.strip().split("+")
        if len(parts) > 2 or not all(parts):
            raise BenchError(f"method {text!r}: expected SEARCHER+HEURISTIC (best-first+dqn) or SEARCHER (genetic)")
        return cls(parts[0], parts[1] if len(parts) == 2 else None)


def _split(values: Iterable[str]) -> list[str]:
    """Repeated options and comma-separated lists alike, order kept, duplicates dropped."""
    out: list[str] = []
    for v in values:
        for item in v.split(","):
            item = item.strip()
            if item and item not in out:
                out.append(item)
    return out


def _heuristic_available(reg, name: str, module_set) -> bool:
    check = getattr(reg.get_class("heuristics", name), "available_for", None)
    return True if check is None else bool(check(module_set))


def methods_for(reg, module_set, requested: Sequence[str] = ()) -> tuple[list[Method], list[str]]:
    """The methods to run on one module set, and notes on defaults left out (a DQN with no trained weights)."""
    notes = []
    explicit = bool(requested)
    names = list(requested) or DEFAULT_METHODS.get(module_set.name, PROTOCOL_METHODS)
    methods = []
    for text in names:
        m = Method.parse(text)
        reg.get_class("searchers", m.searcher)
        if m.heuristic is None:
            # best-first has nothing to order its open set by; better said now than by every run failing
            if m.searcher == "best-first":
                raise BenchError("best-first needs a heuristic: best-first+dqn, best-first+ha-nlp, best-first+none")
        else:
            reg.get_class("heuristics", m.heuristic)
            if not _heuristic_available(reg, m.heuristic, module_set):
                if explicit:
                    raise BenchError(f"method {m.name}: heuristic {m.heuristic} has nothing trained for "
                                     f"{module_set.name} (train it with `modsyn train --set {module_set.name}`)")
                notes.append(f"{module_set.name}: {m.name} left out, {m.heuristic} has no weights for this set")
                continue
        methods.append(m)
    return methods, notes


def task_files_in(directory: str | Path) -> list[Path]:
    d = Path(directory)
    if not d.is_dir():
        raise BenchError(f"--sets {d}: not a directory")
    files = sorted(p for p in d.iterdir() if p.suffix.lower() in TASK_SUFFIXES and p.is_file())
    if not files:
        raise BenchError(f"--sets {d}: no task files (*.json, *.yaml) in it")
    return files


def generate_sets(out: str | Path, seed: int, count: int, n_targets: int = 10) -> list[Path]:
    """The protocol's task sets in OUT/tasks. Made aside first, so that a resumed benchmark keeps its files
    (and their times) and one with another seed is refused before it overwrites the tasks that runs were made on."""
    import tempfile
    from .task import generate_task_files
    if count < 1:
        raise BenchError("--generate: COUNT must be >= 1")
    if n_targets < 1:
        raise BenchError("--targets must be >= 1")
    out = Path(out)
    dest = out / "tasks"
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out, prefix=".tasks-") as tmp:
        fresh = generate_task_files(tmp, seed, count, n_targets)
        for f in fresh:
            old = dest / f.name
            if old.exists() and old.read_bytes() != f.read_bytes():
                raise BenchError(f"{old} is not what --generate {seed} {count} (--targets {n_targets}) writes; "
                                 f"use another --out")
        dest.mkdir(exist_ok=True)
        for f in fresh:
            if not (dest / f.name).exists():
                os.replace(f, dest / f.name)
    return [dest / f.name for f in fresh]


def _task_digest(task_dict: dict) -> str:
    return hashlib.sha256(json.dumps(task_dict, sort_keys=True).encode()).hexdigest()[:16]


def _budget_dict(budget: Budget) -> dict:
    d = {"seconds": budget.seconds, "evaluations": budget.evaluations}
    if budget.first:
        d["first"] = True  # only when set, so that directories written before the option still resume
    return d


def run_path(out: Path, spec: dict) -> Path:
    return Path(out) / "runs" / spec["set"] / spec["method"] / f"{spec['task']}.json"


def plan(reg, task_files: Sequence[Path], set_names: Sequence[str], methods: Sequence[str], budget: Budget,
         seed: int) -> tuple[list[dict], list[str]]:
    """Every run as a plain dict (it crosses process and Ray boundaries), task-major so that a benchmark stopped
    part-way has every method on the same first task sets."""
    from .task import Task
    tasks = []
    seen: dict[str, Path] = {}
    for f in task_files:
        f = Path(f)
        if f.stem in seen:
            raise BenchError(f"task files {seen[f.stem]} and {f} have the same name {f.stem!r}; run files are "
                             f"named after it")
        seen[f.stem] = f
        task = Task.load(f)
        d = task.to_dict()
        tasks.append((f, d, _task_digest(d)))
    per_set, notes = [], []
    for name in set_names:
        ms = reg.module_set(name)
        ms_methods, ms_notes = methods_for(reg, ms, methods)
        notes += ms_notes
        if ms_methods:
            per_set.append((name, ms_methods))
    specs = []
    for f, d, digest in tasks:
        for set_name, ms_methods in per_set:
            for m in ms_methods:
                specs.append({"set": set_name, "method": m.name, "searcher": m.searcher, "heuristic": m.heuristic,
                              "task": f.stem, "task_file": str(f), "task_dict": d, "task_sha256": digest,
                              "budget": _budget_dict(budget), "seed": int(seed)})
    return specs, notes


# -- one run (in a worker process or a Ray task) ---------------------------------------------------------------------
_worker: dict = {"heuristics": {}, "warm": {}}


def _init_worker():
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


def run_one(spec: dict) -> dict:
    """Search one task with one method; returns the run record (the driver writes it)."""
    from . import __version__
    from .arrangement import Arrangement, random_arrangement
    from .cli import default_evaluators
    from .evaluation import EvaluatorStack
    from .registry import registry
    from .search import search
    from .task import Task

    reg = registry()
    ms = reg.module_set(spec["set"])
    task = Task.from_dict(spec["task_dict"])
    stack = EvaluatorStack([reg.evaluator(n) for n in default_evaluators(ms)])
    heuristic = None
    if spec["heuristic"]:
        # kept per process: a learned heuristic loads its network once, not once per run
        key = (spec["set"], spec["heuristic"])
        heuristic = _worker["heuristics"].get(key) or reg.heuristic(spec["heuristic"])
        _worker["heuristics"][key] = heuristic
    searcher = reg.searcher(spec["searcher"])
    warm_key = (spec["set"], spec["method"])
    warmup = 0.0
    if warm_key not in _worker["warm"]:
        # imports, network weights and compiled CasADi functions load here, outside the budget, so that the
        # first run of each worker process is timed like the others
        t0 = time.perf_counter()
        try:
            warm = random_arrangement(ms, np.random.default_rng(0), 7)
        except ValueError:  # a catalogue without 7-joint arms
            warm = random_arrangement(ms, np.random.default_rng(0))
        stack.evaluate(warm, task)
        if heuristic is not None:
            root = Arrangement(ms)
            heuristic.score(root, root.children(), task)
        warmup = time.perf_counter() - t0
        _worker["warm"][warm_key] = warmup
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    b = spec["budget"]
    result = search(task, ms, searcher, stack, heuristic, Budget(b["seconds"], b["evaluations"], b.get("first", False)),
                    spec["seed"])
    record = {k: v for k, v in spec.items() if k != "task_dict"}
    summary = result.summary()
    first, last = result.first_feasible, (result.history[-1] if result.history else None)
    record.update({
        "task_name": task.name, "targets": len(task.targets), "obstacles": len(task.obstacles),
        "evaluators": list(stack.names),
        **summary,
        "found": result.feasible,
        "first": None if first is None else first.to_dict(),
        "best": None if last is None else last.to_dict(),
        "best_infeasible": None if result.best_infeasible is None else {
            "arrangement": list(result.best_infeasible.arrangement.names), "cost": result.best_infeasible.cost,
            "targets_reached": result.best_infeasible.n_reached},
        "warmup_seconds": warmup, "machine": machine_info(), "pid": os.getpid(), "modsyn": __version__,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    })
    return record


# -- files -----------------------------------------------------------------------------------------------------------
def write_run(out: Path, record: dict) -> Path:
    path = run_path(out, record)
    write_atomic(path, json.dumps(record, indent=1, default=json_default) + "\n")
    return path


def load_runs(out: str | Path) -> list[dict]:
    records = []
    for p in sorted(Path(out).glob("runs/*/*/*.json")):
        try:
            records.append(json.loads(p.read_text()))
        except (OSError, json.JSONDecodeError):
            continue  # only a file written by other means can be torn; the run is redone
    return records


def _done(out: Path, specs: list[dict]) -> tuple[list[dict], list[dict]]:
    """Split the planned runs into those already on disk and those to do; refuse to mix budgets or seeds in one
    directory, since the report averages over everything in it."""
    existing = load_runs(out)
    budget, seed = specs[0]["budget"], specs[0]["seed"]
    for r in existing:
        if r.get("budget") != budget or r.get("seed") != seed:
            raise BenchError(f"{out} holds runs with budget {r.get('budget')} and seed {r.get('seed')}, not "
                             f"{budget} and seed {seed}; use another --out or the same arguments")
    by_path = {run_path(out, r): r for r in existing}
    done, todo = [], []
    for s in specs:
        r = by_path.get(run_path(out, s))
        if r is None:
            todo.append(s)
        elif r.get("task_sha256") != s["task_sha256"]:
            raise BenchError(f"{run_path(out, s)} was run on a different task file than {s['task_file']}; use "
                             f"another --out")
        else:
            done.append(s)
    return done, todo


# -- running ---------------------------------------------------------------------------------------------------------
def _label(spec: dict) -> str:
    return f"{spec['set']} {spec['method']} {spec['task']}"


def _pool_results(todo: list[dict], workers: int):
    import concurrent.futures as cf
    import multiprocessing as mp
    # spawn: each worker starts clean and builds its own registry, whatever the driver has imported (fork after
    # torch or CasADi threads have started is not safe)
    pool = cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))), mp_context=mp.get_context("spawn"),
                                  initializer=_init_worker)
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


def _ray_results(todo: list[dict], address: str, workers: int | None):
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


def _ray_wait(ray, refs: dict):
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


@dataclass
class BenchSummary:
    total: int
    skipped: int
    ran: int
    failures: list[tuple[str, str]]
    notes: list[str]
    report: dict


def run_benchmark(out: str | Path, task_files: Sequence[str | Path], set_names: Sequence[str] = (),
                  methods: Sequence[str] = (), budget: Budget | None = None, seed: int = 0,
                  workers: int | None = None, ray_address: str | None = None, progress: bool = True,
                  registry=None, log=None) -> BenchSummary:
    """Run what is not yet in OUT, then rebuild the report. `workers` processes (default: one per core) or Ray."""
    from tqdm import tqdm
    if registry is None:
        from .registry import registry as get_registry
        registry = get_registry()
    out = Path(out)
    budget = budget or Budget(seconds=DEFAULT_SECONDS)
    set_names = _split(set_names) or DEFAULT_SETS
    methods = _split(methods)
    if workers is not None and workers < 1:
        raise BenchError(f"--workers must be >= 1, got {workers}")
    if ray_address and workers is not None and ray_address != "local":
        raise BenchError("--workers sizes the local process pool or a `--ray local` cluster; a Ray cluster at an "
                         "address has its own CPUs")
    specs, notes = plan(registry, task_files, set_names, methods, budget, seed)
    if not specs:
        raise BenchError("nothing to run: no method is available for the chosen module sets")
    done, todo = _done(out, specs)
    cores = os.cpu_count() or 1
    if not ray_address and (workers or cores) > cores:
        notes.append(f"{workers} workers on {cores} cores: concurrent runs share cores, so their times are not "
                     f"comparable with runs that had a core each")
    for note in notes:
        (log or (lambda m: print(m, file=sys.stderr)))(f"note: {note}")
    n_workers = workers or os.cpu_count()
    executor = (f"ray ({ray_address})" if ray_address
                else f"{n_workers} worker process{'es' if n_workers != 1 else ''}")
    failures = []
    if todo:
        results = (_ray_results(todo, ray_address, workers) if ray_address
                   else _pool_results(todo, workers or os.cpu_count() or 1))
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
            report = build_report(out)
    else:
        report = build_report(out)
    return BenchSummary(len(specs), len(done), len(todo) - len(failures), failures, notes, report)


# -- report ----------------------------------------------------------------------------------------------------------
def _method_order(name: str) -> tuple:
    return (PROTOCOL_METHODS.index(name), "") if name in PROTOCOL_METHODS else (len(PROTOCOL_METHODS), name)


def run_rows(records: list[dict]) -> list[dict]:
    rows = []
    for r in records:
        first, best = r.get("first"), r.get("best")
        rows.append({"set": r["set"], "method": r["method"], "task": r["task"], "found": bool(r["found"]),
                     "first_seconds": first and first["seconds"], "first_evaluations": first and first["evaluations"],
                     "first_cost": first and first["cost"], "best_cost": best and best["cost"],
                     "evaluations": r["evaluations"], "seconds": r["seconds"], "stopped_by": r["stopped_by"]})
    rows.sort(key=lambda x: (x["set"], _method_order(x["method"]), x["task"]))
    return rows


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for row in rows:
        cells = []
        for c in CSV_COLUMNS:
            v = row[c]
            cells.append("" if v is None else ("true" if v else "false") if isinstance(v, bool) else
                         repr(float(v)) if isinstance(v, float) else str(v))
        w.writerow(cells)
    return buf.getvalue()


def _mean(xs):
    return statistics.fmean(xs) if xs else None


def _std(xs):
    return statistics.stdev(xs) if len(xs) >= 2 else None


def method_stats(rows: list[dict]) -> dict:
    """Table 1's figures for the runs of one method on one module set: means over the task sets found."""
    found = [r for r in rows if r["found"]]
    t = [r["first_seconds"] for r in found]
    return {"runs": len(rows), "found": len(found), "not_found": len(rows) - len(found),
            "first_seconds_mean": _mean(t), "first_seconds_std": _std(t),
            "first_evaluations_mean": _mean([r["first_evaluations"] for r in found]),
            "first_cost_mean": _mean([r["first_cost"] for r in found]),
            "best_cost_mean": _mean([r["best_cost"] for r in found])}


def _ratio(a, b):
    return None if a is None or not b else a / b


def set_stats(rows: list[dict]) -> dict[str, dict]:
    by_method: dict[str, list] = {}
    for r in rows:
        by_method.setdefault(r["method"], []).append(r)
    stats = {m: method_stats(rs) for m, rs in sorted(by_method.items(), key=lambda kv: _method_order(kv[0]))}
    base = stats.get(BASELINE)
    for s in stats.values():
        s["time_ratio"] = _ratio(s["first_seconds_mean"], base and base["first_seconds_mean"])
        s["evaluations_ratio"] = _ratio(s["first_evaluations_mean"], base and base["first_evaluations_mean"])
    return stats


def _paper_stats(set_name: str) -> dict[str, dict]:
    rows = PAPER.get(set_name, {})
    out = {}
    for m, (t_min, sd_min, ev, c1, cb, nf) in rows.items():
        out[m] = {"runs": PAPER_SETS, "found": PAPER_SETS - nf, "not_found": nf, "first_seconds_mean": t_min * 60,
                  "first_seconds_std": sd_min * 60, "first_evaluations_mean": ev, "first_cost_mean": c1,
                  "best_cost_mean": cb}
    base = out.get(BASELINE)
    for s in out.values():
        s["time_ratio"] = _ratio(s["first_seconds_mean"], base and base["first_seconds_mean"])
        s["evaluations_ratio"] = _ratio(s["first_evaluations_mean"], base and base["first_evaluations_mean"])
    return out


TABLE_HEADER = ["method", "time to first, mean (s)", "std (s)", "mean (min)", "std (min)", "evaluations to first",
                "cost of first", "best cost at end", "none found", "time / DQN", "evaluations / DQN"]


def _fmt(v, digits):
    return "-" if v is None else f"{v:.{digits}f}"


def table_cells(method: str, s: dict) -> list[str]:
    t, sd = s["first_seconds_mean"], s["first_seconds_std"]
    return [method, _fmt(t, 2), _fmt(sd, 2), _fmt(t and t / 60, 3), _fmt(sd and sd / 60, 3),
            _fmt(s["first_evaluations_mean"], 2), _fmt(s["first_cost_mean"], 3), _fmt(s["best_cost_mean"], 3),
            f"{s['not_found']}/{s['runs']}", _fmt(s["time_ratio"], 2), _fmt(s["evaluations_ratio"], 2)]


def _budget_text(b: dict) -> str:
    parts = []
    if b.get("seconds") is not None:
        parts.append(f"{b['seconds']:g} s")
    if b.get("evaluations") is not None:
        parts.append(f"{b['evaluations']} complete-robot evaluations")
    text = " or ".join(parts) + " per run, whichever comes first" if len(parts) > 1 else parts[0] + " per run"
    if b.get("first"):
        text += ", each run ending at its first feasible robot (best cost = cost of first)"
    return text


def _table_md(records: list[dict], rows: list[dict]) -> str:
    budgets = sorted({json.dumps(r["budget"], sort_keys=True) for r in records})
    machines = sorted({(m["host"], m["cpus"], m["processor"], m["platform_processor"], m["gpu"])
                       for m in (r["machine"] for r in records)})
    executors = sorted({r.get("executor", "?") for r in records})
    seeds = sorted({r["seed"] for r in records})
    lines = ["# Benchmark (paper Table 1)", ""]
    lines.append(f"- Budget: {'; '.join(_budget_text(json.loads(b)) for b in budgets)}, the same for every method "
                 f"and task set (the paper: 5 minutes).")
    for host, cpus, proc, raw, gpu in machines:
        gpu_text = "no GPU" if gpu == "none" else "a GPU present but unused (modsyn runs the DQN on the CPU)"
        lines.append(f"- Machine: {host}, {cpus} cores, {gpu_text}; processor {proc} "
                     f"(`platform.processor()`: {raw!r}).")
    lines.append(f"- Runs: {', '.join(executors)}, one run per process at a time, one thread each (torch, BLAS); "
                 f"search seed {', '.join(map(str, seeds))}.")
    lines += ["- Figures are means over the task sets where the method found a feasible robot, as in the paper; "
              "std is the sample standard deviation (n - 1) over the same sets; \"none found\" counts the task sets "
              "with no feasible robot within the budget. Time is search time (from the start of `search()`; worker "
              "start-up and an untimed warm-up of each worker are excluded); evaluations count complete robots "
              "evaluated up to and including the first feasible one. Ratios are to best-first+dqn on this machine; "
              f"in the paper rows, to the paper's DQN. Rows marked \"{PAPER_LABEL}\" are the paper's Table 1.", ""]
    by_set: dict[str, list] = {}
    for r in rows:
        by_set.setdefault(r["set"], []).append(r)
    for set_name, set_rows in sorted(by_set.items()):
        n_tasks = len({r["task"] for r in set_rows})
        lines += [f"## {set_name} ({n_tasks} task sets)", ""]
        lines.append("| " + " | ".join(TABLE_HEADER) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(TABLE_HEADER) - 1)) + "|")
        stats = set_stats(set_rows)
        for m, s in stats.items():
            lines.append("| " + " | ".join(table_cells(m, s)) + " |")
        for m, s in _paper_stats(set_name).items():
            lines.append("| " + " | ".join(table_cells(f"{m} — {PAPER_LABEL}", s)) + " |")
        lines.append("")
        if BASELINE not in stats:
            lines += [f"{BASELINE} was not run on {set_name}, so its rows have no ratios.", ""]
        elif not stats[BASELINE]["found"]:
            lines += [f"{BASELINE} found no feasible robot on {set_name}, so its rows have no ratios.", ""]
    lines += ["## Plots", "",
              "- `anytime.png`: best feasible cost found so far against search time, per method: the median (line) "
              "and interquartile range (band) over the task sets that have a feasible robot by that time; a task "
              "set with none yet is missing from the statistics at that time (not counted as infinite cost), so "
              "the lower panels show the fraction of task sets with a feasible robot, which says how many the "
              "curve above stands on. Each run's curve is a step function of its history of improvements and "
              "stays at its last value once the run has stopped.",
              "- `time_to_first.png`: time and evaluations to the first feasible robot, per method, over the task "
              "sets found (box: quartiles, whiskers 1.5 IQR, points: task sets); the x labels count those not "
              "found.", ""]
    return "\n".join(lines)


def anytime_curves(records: list[dict], grid: np.ndarray) -> np.ndarray:
    """best[run, t]: the best feasible cost of each run by time grid[t]; NaN before its first feasible robot."""
    best = np.full((len(records), len(grid)), np.nan)
    for i, r in enumerate(records):
        hist = r.get("history") or []
        times = np.array([e["seconds"] for e in hist])
        costs = np.array([e["cost"] for e in hist])
        if not len(hist):
            continue
        k = np.searchsorted(times, grid, side="right") - 1
        best[i] = np.where(k >= 0, costs[np.maximum(k, 0)], np.nan)
    return best


def _color(i):
    from matplotlib import colormaps
    return colormaps["tab10"](i % 10)


def _log_axis(axis) -> None:
    """Log scale with plain numbers at 1, 2, 5 x 10^k: the default 3x10^-1 labels are hard to read."""
    from matplotlib import ticker
    axis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(ticker.NullFormatter())


def _by_set_method(records):
    groups: dict[str, dict[str, list]] = {}
    for r in records:
        groups.setdefault(r["set"], {}).setdefault(r["method"], []).append(r)
    return {s: dict(sorted(ms.items(), key=lambda kv: _method_order(kv[0]))) for s, ms in sorted(groups.items())}


def plot_anytime(records: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    groups = _by_set_method(records)
    t_end = max([r["budget"]["seconds"] or 0 for r in records] + [r["seconds"] for r in records])
    firsts = [r["first"]["seconds"] for r in records if r.get("first")]
    t0 = max(1e-3, min(firsts) * 0.5) if firsts else 1e-3
    t0 = min(t0, t_end / 10)
    grid = np.geomspace(t0, t_end, 400)
    all_methods = sorted({r["method"] for r in records}, key=_method_order)
    fig = Figure(figsize=(6.5 * len(groups), 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(groups), squeeze=False, sharex="col", gridspec_kw={"height_ratios": [2.2, 1]})
    for col, (set_name, methods) in enumerate(groups.items()):
        top, bottom = axes[0, col], axes[1, col]
        for method, recs in methods.items():
            c = _color(all_methods.index(method))
            best = anytime_curves(recs, grid)
            have = ~np.isnan(best)
            count = have.sum(axis=0)
            frac = count / len(recs)
            if count.any():
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: nothing found yet
                    q25, med, q75 = np.nanpercentile(best, [25, 50, 75], axis=0)
                n_found = int(sum(bool(r["found"]) for r in recs))
                top.plot(grid, med, drawstyle="steps-post", color=c, lw=2,
                         label=f"{method} ({n_found}/{len(recs)} found)")
                top.fill_between(grid, q25, q75, step="post", color=c, alpha=0.15, lw=0)
            else:
                top.plot([], [], color=c, lw=2, label=f"{method} (0/{len(recs)} found)")
            bottom.plot(grid, frac, drawstyle="steps-post", color=c, lw=2)
        top.set_xscale("log")
        _log_axis(top.xaxis)
        top.set_title(f"{set_name}: best cost found so far")
        top.set_ylabel("best feasible cost (median, IQR)")
        top.grid(True, alpha=0.3)
        top.legend(fontsize=8, loc="best")
        bottom.set_xscale("log")
        _log_axis(bottom.xaxis)
        bottom.set_ylim(-0.03, 1.03)
        bottom.set_xlabel("search time (s, log scale)")
        bottom.set_ylabel("fraction of task sets found")
        bottom.grid(True, alpha=0.3)
    fig.suptitle(f"Anytime best cost ({_budget_text(records[0]['budget'])})")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_atomic(path, buf.getvalue())


def plot_first(records: list[dict], path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    groups = _by_set_method(records)
    all_methods = sorted({r["method"] for r in records}, key=_method_order)
    widths = [max(4.0, 1.6 * len(ms) + 1.5) for ms in groups.values()]  # room for each method's label
    fig = Figure(figsize=(sum(widths), 8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(groups), squeeze=False, gridspec_kw={"width_ratios": widths})
    rng = np.random.default_rng(0)  # jitter of the points only
    for col, (set_name, methods) in enumerate(groups.items()):
        names = list(methods)
        labels = []
        for row, (field, ylabel) in enumerate((("seconds", "time to first feasible (s)"),
                                               ("evaluations", "evaluations to first feasible"))):
            ax = axes[row, col]
            data = [[r["first"][field] for r in recs if r.get("first")] for recs in methods.values()]
            pos = np.arange(1, len(names) + 1)
            nonempty = [i for i, d in enumerate(data) if d]
            if nonempty:
                ax.boxplot([data[i] for i in nonempty], positions=pos[nonempty], widths=0.5, showfliers=False,
                           medianprops={"color": "black"})
            for i, d in enumerate(data):
                ax.scatter(pos[i] + rng.uniform(-0.15, 0.15, len(d)), d, s=14, alpha=0.7,
                           color=_color(all_methods.index(names[i])), zorder=3)
            if any(d for d in data) and all(min(d) > 0 for d in data if d):
                ax.set_yscale("log")
                _log_axis(ax.yaxis)
            if row == 0:
                labels = [f"{m}\n{sum(not r['found'] for r in methods[m])}/{len(methods[m])} none found"
                          for m in names]
                ax.set_title(f"{set_name}: first feasible robot")
            ax.set_xticks(pos, labels, fontsize=8)
            ax.set_xlim(0.4, len(names) + 0.6)
            ax.set_ylabel(ylabel)
            ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.suptitle(f"First feasible robot per task set ({_budget_text(records[0]['budget'])})")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_atomic(path, buf.getvalue())


def build_report(out: str | Path) -> dict:
    """runs.csv, table.md and the plots, from the run files in OUT/runs alone."""
    out = Path(out)
    records = load_runs(out)
    rows = run_rows(records)
    write_atomic(out / "runs.csv", _csv_text(rows))
    paths = {"csv": out / "runs.csv"}
    if records:
        write_atomic(out / "table.md", _table_md(records, rows) + "\n")
        plot_anytime(records, out / "anytime.png")
        plot_first(records, out / "time_to_first.png")
        paths.update(table=out / "table.md", anytime=out / "anytime.png", first=out / "time_to_first.png")
    return paths
