"""Evaluation results and the evaluator stack.

An evaluator (`modsyn.interfaces.Evaluator`) is a class with `name`, `description`, `options` (a table of
`modsyn.interfaces.Option`) and `evaluate(robot, task, previous) -> Evaluation`, where `previous` is the result of the evaluator before it in the
stack (None for the first). Evaluators only ever make targets harder to reach.

Budgets: an evaluator whose `evaluate` (and `evaluate_many`) accepts a `deadline` keyword (a `time.perf_counter()`
value) gets the stack's deadline and stops there, returning an Evaluation with `complete=False` whose unsolved targets
are not reached (failure "time"). The stack skips the evaluators after a deadline has passed, and then counts no
target as reached that not every evaluator has checked, so an incomplete evaluation never claims more than it knows.

Verdicts: an evaluator whose `evaluate` accepts a `fail_fast` keyword (target indices, most likely to fail first)
may stop at the first target it cannot reach and mark the targets it did not attempt not reached, failure "skipped";
its verdict (feasible or not) must be the one a full evaluation gives. Searchers that use only the verdict ask for it
(`SearchContext.evaluate(..., verdict=True)`); an evaluator without the keyword evaluates every target.

Pose checks: the evaluators after the first that test a reached target's pose alone (`PoseCheck`, e.g. `torque`) are
handed to the first as one `refusal` keyword where its `evaluate` (and `evaluate_many`) accepts it, so that an IK
picks, of its solutions, one they accept: a robot within torque limits at another solution of a target is not
failed because the IK's first collision-free solution was overloaded. They still run in their place.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from .arrangement import Arrangement
from .interfaces import BatchEvaluator, PoseCheck, TorqueLimited
from .robot import Robot
from .task import Task


@dataclass
class TargetResult:
    reached: bool
    joint_angles: np.ndarray           # URDF joint order (joint1..jointN)
    position_error: float              # m
    axis_error: float                  # 1 - n . n_EE
    penetration: float = 0.0           # worst interpenetration depth (m) at joint_angles (a fail-fast evaluation
                                       # measures it only where a collision is the failure)
    torques: np.ndarray | None = None  # static joint torques (Nm), when an evaluator computed them
    failure: str = ""                  # why not reached: unreachable | collision | torque | motion | time
    alternatives: list = field(default_factory=list, repr=False)  # other pose solutions, not collision-checked
    orientation_error: float | None = None  # rad, geodesic angle to a full-pose target's orientation (else None)

    def to_dict(self) -> dict:
        return {
            "reached": bool(self.reached),
            "joint_angles": [float(x) for x in self.joint_angles],
            "position_error": float(self.position_error),
            "axis_error": float(self.axis_error),
            **({"orientation_error": float(self.orientation_error)} if self.orientation_error is not None else {}),
            "penetration": float(self.penetration),
            "torques": None if self.torques is None else [float(x) for x in self.torques],
            **({"failure": self.failure} if self.failure else {}),
        }


@dataclass
class Evaluation:
    arrangement: Arrangement
    targets: list[TargetResult]
    cost: float
    evaluators: tuple[str, ...] = ()
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)
    complete: bool = True  # False: a deadline passed inside the evaluation (the targets not solved are not reached)

    @property
    def feasible(self) -> bool:
        return all(t.reached for t in self.targets)

    @property
    def n_reached(self) -> int:
        return sum(t.reached for t in self.targets)

    @property
    def objective(self) -> float:
        """Eq. (6): sum over targets of F = reach - cost."""
        return float(self.n_reached - len(self.targets) * self.cost)

    def to_dict(self) -> dict:
        return {"arrangement": list(self.arrangement.names), "arrangement_string": str(self.arrangement),
                "module_set": self.arrangement.module_set.name, "feasible": self.feasible, "cost": self.cost,
                "n_joints": self.arrangement.n_joints, "mass": self.arrangement.mass,
                "targets_reached": self.n_reached, "targets": [t.to_dict() for t in self.targets],
                "evaluators": list(self.evaluators), **({} if self.complete else {"complete": False}), **self.extra}


class EvaluatorStack:
    """Evaluators run in order on one robot; counts complete-robot evaluations."""

    def __init__(self, evaluators: Sequence):
        if not evaluators:
            raise ValueError("an evaluator stack needs at least one evaluator")
        self.evaluators = list(evaluators)
        self._pose_checks = [ev for ev in self.evaluators[1:] if isinstance(ev, PoseCheck)]
        self.evaluations = 0
        self.seconds = 0.0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.evaluators)

    def get(self, name: str):
        """The evaluator of that name in the stack, or None."""
        return next((e for e in self.evaluators if e.name == name), None)

    def _refusal_kw(self, method) -> dict:
        """{"refusal": f} for the first evaluator's `method` where it takes it and later evaluators check poses:
        f(robot, task, q) is the name of the first pose check refusing q, "" when all accept it."""
        checks = self._pose_checks
        if not checks or not _takes(method, "refusal"):
            return {}

        def refusal(robot, task, q) -> str:
            return next((c.name for c in checks if not c.accepts(robot, task, q)), "")
        return {"refusal": refusal}

    @property
    def torque_margin(self) -> float:
        """The share of each actuator's peak torque that the stack's `torque` evaluator allows, 1 where it has none:
        the limit a searcher's torque pruning and penalties must use to agree with the evaluator."""
        torque = self.get("torque")
        return float(torque.margin) if isinstance(torque, TorqueLimited) else 1.0

    def evaluate(self, arrangement: Arrangement | Robot, task: Task, deadline: float | None = None,
                 fail_fast: Sequence[int] | None = None) -> Evaluation:
        """Run the stack; `deadline` (a time.perf_counter() value) bounds it, see the module docstring.

        `fail_fast`: the target indices most likely to fail first, for a caller that needs only the verdict.
        Evaluators that accept it may stop at the first target not reached, leaving the rest not reached with
        failure "skipped"; the verdict is the full evaluation's (see `casadi-ik`)."""
        t0 = time.perf_counter()
        # every evaluator sees the robot standing at the task's base pose
        robot = (arrangement if isinstance(arrangement, Robot) else Robot(arrangement)).for_task(task)
        result = None
        for ev in self.evaluators:
            if result is not None and _past(deadline):
                result = _cut_short(result)
                break
            kw = {"deadline": deadline} if deadline is not None and _takes(ev.evaluate, "deadline") else {}
            if fail_fast is not None and _takes(ev.evaluate, "fail_fast"):
                kw["fail_fast"] = fail_fast
            if result is None:
                kw.update(self._refusal_kw(ev.evaluate))
            result = _after(ev.evaluate(robot, task, result, **kw), result)
        self.evaluations += 1
        dt = time.perf_counter() - t0
        self.seconds += dt
        return replace(result, evaluators=self.names, seconds=dt)

    def evaluate_many(self, pairs, deadline: float | None = None) -> list[Evaluation]:
        """Evaluate (arrangement or robot, task) pairs; the first evaluator batches them where it can."""
        t0 = time.perf_counter()
        pairs = [((a if isinstance(a, Robot) else Robot(a)).for_task(t), t) for a, t in pairs]
        first, rest = self.evaluators[0], self.evaluators[1:]
        if isinstance(first, BatchEvaluator):
            kw = {"deadline": deadline} if deadline is not None and _takes(first.evaluate_many, "deadline") else {}
            results = first.evaluate_many(pairs, **kw, **self._refusal_kw(first.evaluate_many))
        else:
            kw = {"deadline": deadline} if deadline is not None and _takes(first.evaluate, "deadline") else {}
            kw.update(self._refusal_kw(first.evaluate))
            results = [first.evaluate(r, t, None, **kw) for r, t in pairs]
        for ev in rest:
            if _past(deadline):
                results = [_cut_short(r) for r in results]
                break
            kw = {"deadline": deadline} if deadline is not None and _takes(ev.evaluate, "deadline") else {}
            results = [_after(ev.evaluate(r, t, prev, **kw), prev) for (r, t), prev in zip(pairs, results)]
        self.evaluations += len(pairs)
        dt = time.perf_counter() - t0
        self.seconds += dt
        return [replace(r, evaluators=self.names, seconds=dt / len(pairs)) for r in results]


def _past(deadline: float | None) -> bool:
    return deadline is not None and time.perf_counter() >= deadline


def _takes(method, keyword: str) -> bool:
    try:
        return keyword in inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False


def _after(result: Evaluation, previous: Evaluation | None) -> Evaluation:
    """An evaluator's result keeps its input's incompleteness (plugins need not carry the flag over)."""
    return result if previous is None or previous.complete else replace(result, complete=False)


def _cut_short(result: Evaluation) -> Evaluation:
    """What an evaluation is worth when the evaluators after one were skipped: no target is known to be reached."""
    targets = [t if not t.reached else replace(t, reached=False, failure="time", alternatives=[])
               for t in result.targets]
    return replace(result, targets=targets, complete=False)


def default_evaluators(module_set, task=None) -> list[str]:
    """The evaluator stack a catalogue's hardware needs: reach (IK) always, then the checks its data declares
    (`ModuleSet.checks`, e.g. `["torque"]` where the actuators' peak torques must be respected), then those the task
    asks for (`Task.checks`, e.g. a CoBRA task's joint torque constraint)."""
    return list(dict.fromkeys(["casadi-ik", *module_set.checks, *(task.checks if task is not None else ())]))
