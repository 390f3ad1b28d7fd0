"""The run files of a benchmark directory, `OUT/runs/<set>/<method>/<task>.json`: written atomically by the driver
alone, read back strictly.

A run file that is not a run record (not UTF-8, not JSON, truncated, a list, a field missing or of the wrong type,
or lying about the run it holds) is reported in one line naming the file and then treated as absent: the benchmark
redoes that run instead of stopping. What the report and the resume logic read is checked here, in one place.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Callable

from ..files import atomic_write, json_default
from .plan import BenchError

Warn = Callable[[str], None]


def run_path(out: Path, spec: dict) -> Path:
    set_dir = Path(spec["set"]).stem if Path(spec["set"]).suffix in (".json", ".yaml", ".yml") else spec["set"]
    return Path(out) / "runs" / set_dir / method_dir(spec["method"]) / f"{spec['task']}.json"


def method_dir(method: str) -> str:
    """A method label as one directory name: a label may name a weights file (`best-first+dqn[weights=RUN/best.pt]`),
    whose slashes would otherwise nest directories that the reader never finds."""
    return method.replace("%", "%25").replace("/", "%2F")


def write_run(out: Path, record: dict) -> Path:
    path = run_path(out, record)
    atomic_write(path, json.dumps(record, indent=1, default=json_default) + "\n")
    return path


# -- reading, strictly ----------------------------------------------------------------------------------------------
class _Bad(ValueError):
    pass


def _no_duplicates(pairs):
    d = {}
    for k, v in pairs:
        if k in d:
            raise _Bad(f"key {k!r} appears twice")
        d[k] = v
    return d


def _no_constant(name):
    raise _Bad(f"{name} is not a JSON number")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _field(d: dict, key: str, ok: Callable[[object], bool], what: str, where: str = "", optional=False):
    if key not in d:
        if optional:
            return None
        raise _Bad(f"field {where}{key} is missing")
    if not ok(d[key]):
        raise _Bad(f"field {where}{key} is {d[key]!r}, expected {what}")
    return d[key]


def _check_event(e, where: str) -> None:
    if not isinstance(e, dict):
        raise _Bad(f"field {where} is {e!r}, expected a mapping")
    _field(e, "seconds", lambda v: _is_number(v) and v >= 0, "seconds >= 0", where + ".")
    _field(e, "evaluations", _is_count, "a count", where + ".")
    _field(e, "cost", _is_number, "a finite number", where + ".")
    _field(e, "arrangement", lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
           "a list of module names", where + ".", optional=True)


def _is_str(v) -> bool:
    return isinstance(v, str)


def check_record(r) -> None:
    """Raise ValueError saying what is wrong, where `r` is not a run record the report and resume can use."""
    if not isinstance(r, dict):
        raise _Bad(f"the top level is a {type(r).__name__}, expected a mapping")
    for key in ("set", "method", "task", "stopped_by", "task_sha256"):
        _field(r, key, lambda v: isinstance(v, str) and v != "", "a non-empty string")
    found = _field(r, "found", lambda v: isinstance(v, bool), "true or false")
    _field(r, "evaluations", _is_count, "a count")
    _field(r, "seconds", lambda v: _is_number(v) and v >= 0, "seconds >= 0")
    _field(r, "seed", lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer")
    _field(r, "executor", _is_str, "a string", optional=True)
    b = _field(r, "budget", lambda v: isinstance(v, dict), "a mapping")
    _field(b, "seconds", lambda v: v is None or (_is_number(v) and v > 0), "null or seconds > 0", "budget.")
    _field(b, "evaluations", lambda v: v is None or (_is_count(v) and v >= 1), "null or a count >= 1", "budget.")
    _field(b, "first", lambda v: isinstance(v, bool), "true or false", "budget.", optional=True)
    if b["seconds"] is None and b["evaluations"] is None:
        raise _Bad("field budget has neither seconds nor evaluations")
    m = _field(r, "machine", lambda v: isinstance(v, dict), "a mapping")
    for key in ("host", "processor", "platform_processor", "gpu"):
        _field(m, key, _is_str, "a string", "machine.")
    _field(m, "cpus", lambda v: v is None or (_is_count(v) and v >= 1), "a count of cores", "machine.")
    hist = _field(r, "history", lambda v: isinstance(v, list), "a list")
    for k, e in enumerate(hist):
        _check_event(e, f"history[{k}]")
    for key in ("first", "best"):
        if key not in r:
            raise _Bad(f"field {key} is missing")
        if r[key] is not None:
            _check_event(r[key], key)
        if (r[key] is None) == found:
            raise _Bad(f"field found is {json.dumps(found)} but {key} is {'null' if r[key] is None else 'set'}")


def read_run(path: Path) -> dict:
    """One run file, checked; ValueError (the reason, without the path) where it is not a run record."""
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise _Bad(f"not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise _Bad(f"cannot read ({e.strerror})") from None
    try:
        r = json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_no_constant)
    except json.JSONDecodeError as e:
        raise _Bad(f"not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    check_record(r)
    return r


def read_runs(out: str | Path) -> tuple[list[dict], dict[Path, str]]:
    """The valid run records in OUT, sorted by path, and the reason for each file that is not one."""
    out = Path(out)
    records, bad = [], {}
    for p in sorted(out.glob("runs/*/*/*.json")):
        try:
            r = read_run(p)
        except ValueError as e:
            bad[p] = str(e)
            continue
        if run_path(out, r) != p:
            bad[p] = f"it holds the run {r['set']}/{r['method']}/{r['task']}, which belongs elsewhere"
            continue
        records.append(r)
    return records, bad


def warn_stderr(message: str) -> None:
    print(message, file=sys.stderr)


def bad_run_message(path: Path, why: str, redone: bool) -> str:
    return (f"warning: {path}: not a run record ({why}); "
            + ("the run is done again" if redone else "left out of the report"))


def load_runs(out: str | Path, warn: Warn | None = warn_stderr) -> list[dict]:
    """The valid run records in OUT; each file that is not one is named in one line to `warn` and left out."""
    records, bad = read_runs(out)
    for p, why in bad.items():
        if warn is not None:
            warn(bad_run_message(p, why, redone=False))
    return records


def split_done(out: Path, specs: list[dict]) -> tuple[list[dict], list[dict], dict[Path, str]]:
    """Split the planned runs into those already on disk and those to do, and name the bad run files (a planned
    run whose file is bad is to do); refuse to mix budgets, seeds or evaluator options in one directory, since the
    report averages over everything in it."""
    existing, bad = read_runs(out)
    budget, seed = specs[0]["budget"], specs[0]["seed"]
    options = specs[0].get("evaluator_options", {})
    for r in existing:
        if r["budget"] != budget or r["seed"] != seed:
            raise BenchError(f"{run_path(out, r)} is a run with budget {r['budget']} and seed {r['seed']}, not "
                             f"{budget} and seed {seed}; use another --out or the same arguments")
        if r.get("evaluator_options", {}) != options:
            raise BenchError(f"{run_path(out, r)} is a run with evaluator options {r.get('evaluator_options', {})}, "
                             f"not {options}; use another --out or the same --option")
    by_path = {run_path(out, r): r for r in existing}
    done, todo = [], []
    for s in specs:
        r = by_path.get(run_path(out, s))
        if r is None:
            todo.append(s)
        elif r["task_sha256"] != s["task_sha256"]:
            raise BenchError(f"{run_path(out, s)} was run on a different task file than {s['task_file']}; use "
                             f"another --out")
        else:
            done.append(s)
    return done, todo, bad
