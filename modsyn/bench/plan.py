"""What a benchmark runs: its methods, its task files and the list of runs, each a plain dict."""
from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from ..interfaces import CatalogueSpecific, OptionError
from ..search import Budget

BASELINE = "best-first+dqn"
# the protocol's methods, in the order the report lists them
PROTOCOL_METHODS = ["best-first+dqn", "best-first+ha-nlp", "genetic", "exhaustive", "best-first+none"]
DEFAULT_METHODS = {"hebi-11": PROTOCOL_METHODS, "hebi-16-torque": ["best-first+dqn", "genetic"]}
DEFAULT_SETS = ["hebi-11", "hebi-16-torque"]
DEFAULT_SECONDS = 300.0
TASK_SUFFIXES = (".json", ".yaml", ".yml")


class BenchError(ValueError):
    """A benchmark that cannot start as asked (the CLI shows it as one line)."""


# SEARCHER[NAME=VALUE;...]+HEURISTIC[NAME=VALUE;...], each bracket optional, the heuristic too
_PART = r"([^\[\]+]+)(?:\[([^\]]*)\])?"
_METHOD = re.compile(rf"{_PART}(?:\+{_PART})?")


def _options(inner: str | None, where: str) -> tuple[tuple[str, str], ...]:
    if inner is None:
        return ()
    pairs = [p.partition("=") for p in inner.split(";")]
    if not all(k.strip() and eq and v.strip() for k, eq, v in pairs):
        raise BenchError(f"method {where}: options are [NAME=VALUE;NAME=VALUE], got [{inner}]")
    return tuple((k.strip(), v.strip()) for k, _, v in pairs)


def _bracket(options: tuple[tuple[str, str], ...]) -> str:
    return "[" + ";".join(f"{k}={v}" for k, v in options) + "]" if options else ""


@dataclass(frozen=True)
class Method:
    searcher: str
    heuristic: str | None
    heuristic_options: tuple[tuple[str, str], ...] = ()  # `best-first+dqn[weights=universal]`
    searcher_options: tuple[tuple[str, str], ...] = ()   # `anytime[prove=true]+dqn`

    @property
    def name(self) -> str:
        searcher = self.searcher + _bracket(self.searcher_options)
        return searcher if self.heuristic is None else f"{searcher}+{self.heuristic}{_bracket(self.heuristic_options)}"

    @classmethod
    def parse(cls, text: str) -> "Method":
        text = text.strip()
        m = _METHOD.fullmatch(text)
        if m is None or not m.group(1).strip() or (m.group(3) is not None and not m.group(3).strip()):
            raise BenchError(f"method {text!r}: expected SEARCHER+HEURISTIC (best-first+dqn), SEARCHER (genetic), "
                             f"each with options in brackets: SEARCHER[NAME=VALUE]+HEURISTIC[NAME=VALUE]")
        searcher, s_inner, heuristic, h_inner = m.groups()
        return cls(searcher.strip(), heuristic and heuristic.strip(), _options(h_inner, text),
                   _options(s_inner, text))


def method_order(name: str) -> tuple:
    """Sort key: the protocol's methods in its order, then any others by name."""
    return (PROTOCOL_METHODS.index(name), "") if name in PROTOCOL_METHODS else (len(PROTOCOL_METHODS), name)


def split_list(values: Iterable[str]) -> list[str]:
    """Repeated options and comma-separated lists alike, order kept, duplicates dropped; a comma inside brackets
    is an option's (`anytime[improve=neighbours,frontier]+dqn`)."""
    out: list[str] = []
    for v in values:
        for item in re.split(r",(?![^\[]*\])", v):
            item = item.strip()
            if item and item not in out:
                out.append(item)
    return out


def _heuristic_available(reg, name: str, module_set) -> bool:
    cls = reg.get_class("heuristics", name)
    return not isinstance(cls, CatalogueSpecific) or bool(cls.available_for(module_set))


def methods_for(reg, module_set, requested: Sequence[str] = ()) -> tuple[list[Method], list[str]]:
    """The methods to run on one module set, and notes on defaults left out (a DQN with no trained weights)."""
    notes = []
    explicit = bool(requested)
    names = list(requested) or DEFAULT_METHODS.get(module_set.name, PROTOCOL_METHODS)
    methods = []
    for text in names:
        m = Method.parse(text)
        try:  # checked by the searcher's option table now, not by every run failing
            reg.options("searchers", m.searcher, dict(m.searcher_options), text=True)
        except OptionError as e:
            raise BenchError(f"method {m.name}: {e}") from None
        if m.heuristic is None:
            # best-first has nothing to order its open set by; better said now than by every run failing
            if m.searcher == "best-first":
                raise BenchError("best-first needs a heuristic: best-first+dqn, best-first+ha-nlp, best-first+none")
        else:
            reg.get_class("heuristics", m.heuristic)
            named_weights = any(k == "weights" for k, _ in m.heuristic_options)  # the user chose the network
            if not named_weights and not _heuristic_available(reg, m.heuristic, module_set):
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
    from ..task import generate_task_files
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


def task_digest(task_dict: dict) -> str:
    return hashlib.sha256(json.dumps(task_dict, sort_keys=True).encode()).hexdigest()[:16]


def budget_dict(budget: Budget) -> dict:
    d = {"seconds": budget.seconds, "evaluations": budget.evaluations}
    if budget.first:
        d["first"] = True  # only when set, so that directories written before the option still resume
    return d


def budget_text(b: dict) -> str:
    """A run budget as the report says it: `20 s per run`, `... whichever comes first`."""
    parts = []
    if b.get("seconds") is not None:
        parts.append(f"{b['seconds']:g} s")
    if b.get("evaluations") is not None:
        parts.append(f"{b['evaluations']} complete-robot evaluations")
    text = " or ".join(parts) + " per run, whichever comes first" if len(parts) > 1 else parts[0] + " per run"
    if b.get("first"):
        text += ", each run ending at its first feasible robot (best cost = cost of first)"
    return text


def _load_task_dict(path: Path) -> dict:
    from ..task import Task
    try:
        return Task.load(path).to_dict()
    except UnicodeDecodeError as e:
        raise BenchError(f"{path}: not UTF-8 text (byte {e.start})") from None
    except ValueError as e:
        # the task loader names the field; the benchmark reads many files, so the file is named as well
        raise BenchError(str(e) if str(path) in str(e) else f"{path}: {e}") from None


def plan(reg, task_files: Sequence[Path], set_names: Sequence[str], methods: Sequence[str], budget: Budget,
         seed: int, evaluator_options: dict | None = None) -> tuple[list[dict], list[str]]:
    """Every run as a plain dict (it crosses process and Ray boundaries), task-major so that a benchmark stopped
    part-way has every method on the same first task sets. `evaluator_options` (name: text) must each be an option
    of some installed evaluator, and parse by its table."""
    evaluator_options = dict(evaluator_options or {})
    for key, text in evaluator_options.items():
        owners = [n for n in reg.names("evaluators") if reg.declared("evaluators", n, {key: text})]
        if not owners:
            raise BenchError(f"--option {key}: no installed evaluator has such an option")
        for n in owners:
            try:
                reg.options("evaluators", n, {key: text}, text=True)
            except ValueError as e:
                raise BenchError(f"--option {key}={text}: {e}") from None
    tasks = []
    seen: dict[str, Path] = {}
    for f in task_files:
        f = Path(f)
        if f.stem in seen:
            raise BenchError(f"task files {seen[f.stem]} and {f} have the same name {f.stem!r}; run files are "
                             f"named after it")
        seen[f.stem] = f
        d = _load_task_dict(f)
        tasks.append((f, d, task_digest(d)))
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
                              **({"heuristic_options": dict(m.heuristic_options)} if m.heuristic_options else {}),
                              **({"searcher_options": dict(m.searcher_options)} if m.searcher_options else {}),
                              "task": f.stem, "task_file": str(f), "task_dict": d, "task_sha256": digest,
                              "budget": budget_dict(budget), "seed": int(seed),
                              **({"evaluator_options": evaluator_options} if evaluator_options else {})})
    return specs, notes
