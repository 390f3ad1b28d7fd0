"""What a plugin is: the interfaces of evaluators, heuristics and searchers (`typing.Protocol`), their optional parts,
and the one way a plugin declares its options (`Option`).

A plugin class has `name`, `description` and `options`, a table `{option name: Option(default, type, help, check)}`.
The registry checks every class against its group's protocol when it loads it and names what is missing; it turns
command-line text into typed values by the table, fills in the defaults and refuses unknown options by name, so a
plugin's `__init__` receives validated values only. A plugin that derives from `Configurable` gets the same treatment
when it is called directly (tests, other code), so its `__init__` declares its options keyword-only, without
defaults: each default is written once, in the table.

The older table form `{name: (default, help)}` still works for third-party plugins: such options are passed through
untyped (text parsed as JSON where it can be, else kept as a string) and the plugin's own `__init__` validates them.
"""
from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, ClassVar, Iterable, Iterator, Mapping, Protocol, runtime_checkable

if TYPE_CHECKING:  # the interfaces name these types; importing them here would make every plugin load the core
    import numpy as np

    from .arrangement import Arrangement
    from .evaluation import Evaluation
    from .moduleset import ModuleSet
    from .robot import Robot
    from .search import SearchContext
    from .task import Task


class OptionError(ValueError):
    """A plugin option refused; the message names the plugin and the option."""


class UnknownOption(OptionError, LookupError):
    """An option the plugin does not declare."""


# -- options ---------------------------------------------------------------------------------------------------------
TYPE_NAMES = {int: "an integer", float: "a number", bool: "true or false", str: "a string", list: "a list",
              dict: "a mapping"}


@dataclass(frozen=True)
class Option:
    """One plugin option. `type` is int, float, bool, str, list or dict (None: any value, the old table form);
    `check(value)` returns a problem (e.g. "must be >= 1") or None; `None` is a valid value only where the default
    is None (e.g. "use the task's value")."""

    default: Any
    type: type | None
    help: str
    check: Callable[[Any], str | None] | None = None

    @property
    def nullable(self) -> bool:
        return self.default is None

    def value(self, v, name: str = "option"):
        """A typed value (from Python or parsed JSON), strictly: ints stay ints, booleans are real booleans, numbers
        are finite; then the option's check."""
        if v is None:
            if self.nullable or self.type is None:
                return None
            raise OptionError(f"{name}: expected {TYPE_NAMES[self.type]}, got None")
        t = self.type
        if t is None:
            return v
        ok = {
            int: lambda: isinstance(v, int) and not isinstance(v, bool) or _is_numpy(v, "integer"),
            float: lambda: isinstance(v, (int, float)) and not isinstance(v, bool) or _is_numpy(v, "number"),
            bool: lambda: isinstance(v, bool) or _is_numpy(v, "bool_"),
            str: lambda: isinstance(v, (str, os.PathLike)),
            list: lambda: isinstance(v, (list, tuple)),
            dict: lambda: isinstance(v, dict),
        }[t]()
        if not ok:
            raise OptionError(f"{name}: expected {TYPE_NAMES[t]}, got {_show(v)}")
        if t is float:
            try:
                v = float(v)
            except OverflowError:
                raise OptionError(f"{name}: number too large") from None
            if not math.isfinite(v):
                raise OptionError(f"{name}: must be finite, got {v}")
        v = {int: int, bool: bool, str: os.fspath, list: list}.get(t, lambda x: x)(v)
        if self.check is not None:
            problem = self.check(v)
            if problem:
                raise OptionError(f"{name}: {problem}, got {_show(v)}")
        return v

    def parse(self, text: str, name: str = "option"):
        """A value from command-line text: a string option takes the text as it is; every other type reads it as
        JSON (no NaN or Infinity), so `restarts=8` is 8, `simplify=false` is False and `simplify=maybe` is refused."""
        if self.nullable and text.strip().lower() in ("null", "none"):
            return None
        if self.type is str:
            return self.value(text, name)
        if self.type is bool and text.strip().lower() in ("true", "false"):
            return self.value(text.strip().lower() == "true", name)
        try:
            v = json.loads(text, parse_constant=_no_constant)
        except (json.JSONDecodeError, ValueError):
            if self.type is None:  # the old table form: text that is no JSON is a string
                return text
            raise OptionError(f"{name}: expected {TYPE_NAMES[self.type]}, got {text!r}") from None
        return self.value(v, name)

    def describe(self) -> str:
        kind = TYPE_NAMES.get(self.type, "any value") if self.type else "any value"
        return f"{self.help} ({kind}; default {self.default!r})"


def _no_constant(name):
    raise ValueError(f"{name} is not a finite number")


def _is_numpy(v, kind: str) -> bool:
    import numpy as np
    return isinstance(v, getattr(np, kind))


def _show(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


# checks: each returns the problem with a value, or None
def at_least(lo):
    return lambda v: None if v >= lo else f"must be >= {lo}"


def above(lo):
    return lambda v: None if v > lo else f"must be > {lo}"


def between(lo, hi, open_low: bool = False):
    return lambda v: None if (lo < v if open_low else lo <= v) and v <= hi else \
        f"must be within {'(' if open_low else '['}{lo}, {hi}]"


def one_of(*choices):
    return lambda v: None if v in choices else f"must be one of {', '.join(map(str, choices))}"


def options_of(cls) -> dict[str, Option]:
    """A plugin's option table as `Option`s (the old `(default, help)` tuples read as untyped options)."""
    table = getattr(cls, "options", {}) or {}
    if not isinstance(table, Mapping):
        raise OptionError(f"options: expected a mapping of option names, got {_show(table)}")
    out = {}
    for k, o in table.items():
        if isinstance(o, Option):
            out[k] = o
        elif isinstance(o, tuple) and len(o) == 2 and isinstance(o[1], str):
            out[k] = Option(o[0], None, o[1])
        else:
            raise OptionError(f"options.{k}: expected Option(default, type, help, check), got {_show(o)}")
    return out


def resolve_options(cls, given: Mapping[str, Any], text: bool = False, what: str | None = None) -> dict:
    """The keyword arguments a plugin's `__init__` receives: given values validated (parsed first where `text`),
    defaults filled for typed options; an unknown option is refused by name."""
    table = options_of(cls)
    what = what or f"{getattr(cls, 'name', cls.__name__)}"
    unknown = sorted(set(given) - set(table))
    if unknown:
        raise UnknownOption(f"{what}: unknown option(s) {', '.join(unknown)}; options: {', '.join(table) or 'none'}")
    out = {}
    for k, opt in table.items():
        field = f"{what}: option {k}"
        if k in given:
            v = given[k]
            out[k] = opt.parse(v, field) if text and isinstance(v, str) else opt.value(v, field)
        elif opt.type is not None:
            out[k] = opt.value(opt.default, field)
    return out


class Configurable:
    """Base of plugins whose options are `Option`s: however the class is called, its `__init__` receives every
    declared option, validated, with the table's defaults filled in."""

    options: ClassVar[Mapping[str, Option]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is None or getattr(init, "_resolves_options", False):
            return

        @functools.wraps(init)
        def __init__(self, registry=None, **given):
            init(self, registry, **resolve_options(cls, given))

        __init__._resolves_options = True
        cls.__init__ = __init__


# -- the protocols -------------------------------------------------------------------------------------------------
@runtime_checkable
class Evaluator(Protocol):
    """Judges a robot on a task: per-target results (reached, joint angles, errors, torques...). `previous` is the
    result of the evaluator before it in the stack (None for the first); an evaluator only makes targets harder."""

    name: str
    description: str
    options: Mapping[str, Option]

    def evaluate(self, robot: "Robot", task: "Task", previous: "Evaluation | None") -> "Evaluation": ...


@runtime_checkable
class Heuristic(Protocol):
    """Scores the children of a partial arrangement for a task: higher is more promising (eq. 11)."""

    name: str
    description: str
    options: Mapping[str, Option]

    def score(self, parent: "Arrangement", children: "list[Arrangement]", task: "Task") -> "np.ndarray": ...


@runtime_checkable
class Searcher(Protocol):
    """Explores arrangements under the context's budget: a generator that calls `ctx.evaluate(arrangement)` for
    complete robots and `ctx.score(parent, children)` for partial ones, yielding after each evaluation."""

    name: str
    description: str
    options: Mapping[str, Option]

    def run(self, ctx: "SearchContext") -> Iterator: ...


# optional parts, each checked where it is used
@runtime_checkable
class Prepares(Protocol):
    """One-time set-up for a search (networks loaded, functions compiled) before its clock starts."""

    def prepare(self, module_set: "ModuleSet", task: "Task") -> None: ...


@runtime_checkable
class AsksProbe(Protocol):
    """A heuristic that says whether best-first should first follow its best child from the root to one complete
    robot (the searchers' `probe`, where not set), and whether every robot after it too (`dives`): properties of how
    its estimates were measured to behave."""

    def wants_probe(self, module_set: "ModuleSet", task: "Task") -> bool: ...

    def wants_dives(self, module_set: "ModuleSet", task: "Task") -> bool: ...


@runtime_checkable
class Portfolio(Protocol):
    """A heuristic made of several estimates (e.g. networks trained differently) that best-first's dives take turns
    with, each in an open set of its own (`best-first`'s `Turns`), in the shares `turns` gives. Its `score` is what
    the members agree on (their mean), for every other use."""

    def turns(self, module_set: "ModuleSet", task: "Task") -> "tuple[int, ...]":
        """Evaluations each member takes per cycle, member 0 first; one entry per member."""
        ...

    def score_member(self, parent: "Arrangement", children: "list[Arrangement]", task: "Task",
                     member: int) -> "np.ndarray":
        """h of each child by member `member` (0 .. len(turns) - 1)."""
        ...


@runtime_checkable
class BatchEvaluator(Protocol):
    """An evaluator that evaluates several (robot, task) pairs in one batched computation."""

    def evaluate_many(self, pairs: "list[tuple[Robot, Task]]") -> "list[Evaluation]": ...


@runtime_checkable
class CatalogueSpecific(Protocol):
    """A plugin (class) that works for some catalogues only, e.g. a learned heuristic without weights for others."""

    def available_for(self, module_set: "ModuleSet") -> bool: ...


@runtime_checkable
class Reports(Protocol):
    """A plugin that names what it used for one search beyond its options (e.g. which trained weights it loaded),
    so that a result says how it was made."""

    def provenance(self, module_set: "ModuleSet", task: "Task") -> dict: ...


@runtime_checkable
class TorqueLimited(Protocol):
    """An evaluator that refuses joint torques beyond `margin` x each actuator's peak torque (the `torque` evaluator);
    searchers prune and penalise with the same margin (`EvaluatorStack.torque_margin`)."""

    margin: float


@runtime_checkable
class PoseCheck(Protocol):
    """An evaluator whose test of a reached target is a test of the pose alone (the `torque` evaluator: static
    torques at the joint angles). The stack hands the IK evaluator the later pose checks as one `refusal(robot, task,
    q) -> str` (the name of the first check refusing q, "" when all pass), so the IK keeps looking until a solution
    passes them instead of stopping at the first collision-free one; an IK evaluator takes it as a keyword of
    `evaluate`/`evaluate_many`. The check still runs in its place in the stack."""

    name: str

    def accepts(self, robot: "Robot", task: "Task", q: "np.ndarray") -> bool: ...


@runtime_checkable
class Trainable(Protocol):
    """A heuristic (class) that trains itself: `train(module_set=NAME_OR_PATH, out=DIR, episodes=, minutes=,
    resume=, seed=, **options) -> summary` with `summary["best_validation"]`, `["episodes"]`, `["wall_seconds"]`."""

    def train(self, **kwargs) -> dict: ...


class ModuleSetProvider(Protocol):
    """A catalogue plugin's hook: `modsyn_module_sets()` returns `ModuleSet` values and/or paths of JSON/YAML
    catalogue files (loaded, validated, when a set is first asked for)."""

    def modsyn_module_sets(self) -> "Iterable[ModuleSet | str | os.PathLike]": ...


PROTOCOLS = {"evaluators": Evaluator, "heuristics": Heuristic, "searchers": Searcher}


def missing_members(cls, protocol) -> list[str]:
    """What `cls` lacks of `protocol` (attributes, methods), and an option table that is not one; [] when it
    conforms."""
    missing = []
    for klass in protocol.__mro__:
        if klass in (Protocol, object, Configurable) or not getattr(klass, "_is_protocol", False):
            continue
        for member in getattr(klass, "__annotations__", {}):
            if not hasattr(cls, member):
                missing.append(member)
        for member, v in vars(klass).items():
            if callable(v) and not member.startswith("_") and not callable(getattr(cls, member, None)):
                missing.append(f"{member}()")
    if not isinstance(getattr(cls, "name", None), str) and "name" not in missing:
        missing.append("name (a string)")
    if "options" not in missing:
        try:
            options_of(cls)
        except OptionError as e:
            missing.append(f"a valid option table ({e})")
    return missing
