"""The search interface: a searcher explores arrangements under a budget and reports as it goes (anytime).

A searcher (`modsyn.interfaces.Searcher`, like the heuristic's protocol) is a class with `name`, `description`,
`options` and `run(ctx)`, a generator that calls
`ctx.evaluate(arrangement)` for complete robots and `ctx.heuristic.score(...)` for partial ones, and yields after
each evaluation so the driver can report progress and stop it when the budget is spent. A heuristic is a class with
`name`, `description`, `options` and `score(parent, children, task) -> array of h` (higher is more promising).

`search()` drives both and returns a `SearchResult`: the cheapest feasible robot found, or the best infeasible one,
marked as such.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

from . import taskfile
from .arrangement import Arrangement
from .evaluation import Evaluation, EvaluatorStack
from .interfaces import Portfolio, Prepares
from .moduleset import ModuleSet
from .task import Task


@dataclass(frozen=True)
class Budget:
    seconds: float | None = None
    evaluations: int | None = None
    first: bool = False  # end at the first feasible robot: for time-to-first studies, where later work is waste
    # end when the best robot is proven optimal (gap 0); with no other limit, run until then
    prove: bool = False

    def __post_init__(self):
        if self.seconds is None and self.evaluations is None and not self.prove:
            raise ValueError("a search budget needs a time limit and/or a number of evaluations")
        if self.seconds is not None and not self.seconds > 0:
            raise ValueError(f"time limit must be positive, got {self.seconds}")
        if self.evaluations is not None and self.evaluations < 1:
            raise ValueError(f"evaluation budget must be >= 1, got {self.evaluations}")


@dataclass(frozen=True)
class Event:
    """A feasible robot found: its arrangement, cost, and when (search seconds, evaluations so far)."""
    seconds: float
    evaluations: int
    cost: float
    arrangement: Arrangement
    improved: bool

    def to_dict(self) -> dict:
        return {"seconds": self.seconds, "evaluations": self.evaluations, "cost": self.cost,
                "arrangement": list(self.arrangement.names)}


class BudgetExhausted(Exception):
    """Raised inside a searcher when it asks for work after the budget is spent."""


class SearchContext:
    """What a searcher may use: the task, the catalogue, the (caching) evaluator, the heuristic, an RNG, the clock."""

    def __init__(self, task: Task, module_set: ModuleSet, evaluator: EvaluatorStack, heuristic, budget: Budget,
                 seed: int = 0, on_event: Callable[[Event], None] | None = None):
        self.task = task
        self.module_set = module_set
        self.evaluator = evaluator
        self.heuristic = heuristic
        self.budget = budget
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.on_event = on_event
        self.cache: dict[Arrangement, Evaluation] = {}
        self.evaluations = 0
        self.heuristic_calls = 0
        self.history: list[Event] = []
        self.stats: dict = {}  # searcher-specific counts (e.g. pruned candidates), reported in result.json
        self.best: Evaluation | None = None
        self.best_infeasible: Evaluation | None = None
        # a certified lower bound on the cost of every feasible robot not yet evaluated, kept by searchers that can
        # (every arrangement cheaper than it has been evaluated infeasible or ruled out by a necessary check)
        self.lower_bound: float | None = None
        self.floor: float | None = None  # the bound any search starts from (set by `search()`)
        self.bound_history: list[tuple[float, int, float]] = []  # (seconds, evaluations, bound) as it rises
        self.proven: tuple[float, int] | None = None  # (seconds, evaluations) when the gap first closed
        self._t0 = time.perf_counter()
        self.stopped_by = "exhausted"
        # per target, how often an evaluation failed it: the order of `evaluate(..., verdict=True)`
        self._failures = np.zeros(len(task.targets), dtype=int)
        self._distance = -np.linalg.norm(task.target_array[:, :3] - taskfile.base_point(task), axis=1)

    @cached_property
    def pruner(self):
        """The necessary checks of this task, catalogue and evaluator stack (`modsyn.bounds.Pruner`), built once:
        `search()` and the searcher share its proofs (the tool check's are the costly ones)."""
        from .bounds import Pruner
        return Pruner(self.task, self.module_set, self.evaluator.names, self.evaluator.torque_margin)

    def _likely_failures(self) -> list[int]:
        """Target indices, most often failed first; before any failure (and among equals), the farthest first."""
        return [int(i) for i in np.lexsort((self._distance, -self._failures))]

    def elapsed(self) -> float:
        return time.perf_counter() - self._t0

    def out_of_budget(self) -> bool:
        b = self.budget
        if b.evaluations is not None and self.evaluations >= b.evaluations:
            self.stopped_by = "evaluations"
            return True
        if b.seconds is not None and self.elapsed() >= b.seconds:
            self.stopped_by = "time"
            return True
        if b.first and self.best is not None:
            self.stopped_by = "first"
            return True
        if b.prove and self.gap() == 0.0:
            self.stopped_by = "proven"
            return True
        return False

    def bound(self) -> float | None:
        """The certified lower bound on the cheapest feasible cost: the searcher's or the root's (`floor`),
        whichever is higher, capped by the best found."""
        lb = max((b for b in (self.lower_bound, self.floor) if b is not None), default=None)
        if self.best is not None:
            lb = self.best.cost if lb is None else min(lb, self.best.cost)
        return lb

    def gap(self) -> float | None:
        """(best - bound) / bound, 0 when the best is proven optimal; None without a feasible robot or a bound."""
        return optimality_gap(None if self.best is None else self.best.cost, self.bound())

    def evaluate(self, arrangement: Arrangement, verdict: bool = False) -> Evaluation:
        """Evaluate a complete robot; an arrangement already evaluated is answered from the cache, uncounted.

        `verdict=True`, for a searcher that uses only feasible-or-not: the targets that failed most often so far
        are tried first and the evaluation may stop at the first one not reached (the others: failure "skipped").
        The verdict is the full evaluation's; an infeasible answer then carries less about its other targets."""
        if arrangement in self.cache:
            return self.cache[arrangement]
        if self.out_of_budget():
            raise BudgetExhausted
        kw = {"fail_fast": self._likely_failures()} if verdict else {}
        if self.budget.seconds is not None:
            # the evaluators look at the clock inside their batches: a huge task cannot overrun the budget
            kw["deadline"] = self._t0 + self.budget.seconds
        ev = self.evaluator.evaluate(arrangement, self.task, **kw)
        for i, t in enumerate(ev.targets):
            if not t.reached and t.failure not in ("skipped", "time"):
                self._failures[i] += 1
        if not ev.complete:  # the clock ran out inside the evaluation: keep what it found, uncached, and stop
            self.stopped_by = "time"
            if self.best_infeasible is None or ev.n_reached > self.best_infeasible.n_reached:
                self.best_infeasible = ev
            raise BudgetExhausted
        self.evaluations += 1
        self.cache[arrangement] = ev
        if ev.feasible:
            improved = self.best is None or ev.cost < self.best.cost - 1e-12
            if improved:
                self.best = ev
                event = Event(self.elapsed(), self.evaluations, ev.cost, arrangement, True)
                self.history.append(event)
                if self.on_event:
                    self.on_event(event)
        elif self.best_infeasible is None or (ev.n_reached, -ev.cost) > (self.best_infeasible.n_reached,
                                                                         -self.best_infeasible.cost):
            self.best_infeasible = ev
        return ev

    def score(self, parent: Arrangement, children: list[Arrangement], member: int | None = None) -> np.ndarray:
        """h of each child; with `member`, that member's of a `Portfolio` heuristic."""
        if self.out_of_budget():
            raise BudgetExhausted
        self.heuristic_calls += 1
        if member is not None:
            return np.asarray(self.heuristic.score_member(parent, children, self.task, member), dtype=float)
        return np.asarray(self.heuristic.score(parent, children, self.task), dtype=float)

    def turns(self) -> tuple[int, ...]:
        """Evaluations per cycle of each member of the heuristic (`Portfolio`; (1,) for any other heuristic)."""
        if isinstance(self.heuristic, Portfolio):
            return tuple(int(n) for n in self.heuristic.turns(self.module_set, self.task))
        return (1,)


@dataclass
class SearchResult:
    best: Evaluation | None             # cheapest feasible robot, or None
    best_infeasible: Evaluation | None  # the robot reaching most targets (then cheapest), when none is feasible
    history: list[Event]                # every improvement of the best feasible cost
    evaluations: int
    seconds: float
    stopped_by: str                     # time | evaluations | first | proven | exhausted (nothing left to try)
    heuristic_calls: int = 0
    stats: dict = field(default_factory=dict)
    # certified lower bound on the cheapest feasible cost (relative to the evaluators' verdict): inf when the search
    # ruled out every arrangement, None when nothing bounds it (e.g. negative cost weights)
    lower_bound: float | None = None
    bound_history: list = field(default_factory=list)
    proven: tuple[float, int] | None = None

    @property
    def gap(self) -> float | None:
        return optimality_gap(None if self.best is None else self.best.cost, self.lower_bound)

    @property
    def feasible(self) -> bool:
        return self.best is not None

    @property
    def answer(self) -> Evaluation | None:
        return self.best or self.best_infeasible

    @property
    def first_feasible(self) -> Event | None:
        return self.history[0] if self.history else None

    def summary(self) -> dict:
        first = self.first_feasible
        last = self.history[-1] if self.history else None
        return {
            "first_feasible": None if first is None else {"seconds": first.seconds, "evaluations": first.evaluations,
                                                          "cost": first.cost},
            "best": None if last is None else {"seconds": last.seconds, "evaluations": last.evaluations,
                                               "cost": last.cost},
            "history": [e.to_dict() for e in self.history],
            "evaluations": self.evaluations,
            "heuristic_calls": self.heuristic_calls,
            "seconds": self.seconds,
            "stopped_by": self.stopped_by,
            # JSON has no infinity: a search that ruled out every arrangement says so instead
            "lower_bound": self.lower_bound if self.lower_bound is not None and math.isfinite(self.lower_bound)
            else None,
            "gap": self.gap,
            **({"proven_infeasible": True} if self.lower_bound == math.inf else {}),
            "proven": None if self.proven is None else {"seconds": self.proven[0], "evaluations": self.proven[1]},
            "bound_history": [[t, n, b if math.isfinite(b) else None] for t, n, b in self.bound_history],
            **({"stats": self.stats} if self.stats else {}),
        }


def optimality_gap(best: float | None, bound: float | None) -> float | None:
    """(best - bound) / bound: how much cheaper than the best a feasible robot could still be, relative to the
    bound; 0 when the best is proven optimal, None without a feasible robot or a positive bound."""
    if best is None or bound is None or not bound > 0:
        return None
    return max(0.0, (best - bound) / bound) if best - bound > 1e-9 * max(1.0, abs(best)) else 0.0


def search(task: Task, module_set: ModuleSet, searcher, evaluator: EvaluatorStack, heuristic, budget: Budget,
           seed: int = 0, on_event: Callable[[Event], None] | None = None,
           on_progress: Callable[[SearchContext], None] | None = None) -> SearchResult:
    # one-time set-up (loading networks, building and compiling functions) is not search time
    for part in [*evaluator.evaluators, heuristic]:
        if isinstance(part, Prepares):
            part.prepare(module_set, task)
    ctx = SearchContext(task, module_set, evaluator, heuristic, budget, seed, on_event)
    if task.w_joints >= 0 and task.w_mass >= 0:
        ctx.floor = ctx.pruner.root_bound()
    unreachable = ctx.pruner.unreachable()
    if unreachable:
        # proven before any evaluation: every end-effector overlaps an obstacle at some target, whatever holds it
        ctx.lower_bound = math.inf
        ctx.stats["unreachable"] = [b.message() for b in unreachable]
    else:
        try:
            for _ in searcher.run(ctx):
                _note_bound(ctx)
                if on_progress:
                    on_progress(ctx)
                if ctx.out_of_budget():
                    break
        except BudgetExhausted:
            pass
    _note_bound(ctx)
    return SearchResult(ctx.best, None if ctx.best else ctx.best_infeasible, ctx.history, ctx.evaluations,
                        ctx.elapsed(), ctx.stopped_by, ctx.heuristic_calls, ctx.stats, ctx.bound(),
                        ctx.bound_history, ctx.proven)


def _note_bound(ctx: SearchContext) -> None:
    """Record the bound when it has risen by 0.1 % (or closed the gap), and when the gap first closed."""
    b = ctx.bound()
    if b is None:
        return
    last = ctx.bound_history[-1][2] if ctx.bound_history else None
    if last is None or b > last + 1e-3 * abs(last) or (b > last and ctx.gap() == 0.0):
        ctx.bound_history.append((ctx.elapsed(), ctx.evaluations, b))
    if ctx.proven is None and ctx.gap() == 0.0:
        ctx.proven = (ctx.elapsed(), ctx.evaluations)
