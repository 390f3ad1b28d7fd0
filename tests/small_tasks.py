"""Small design tasks whose optimum is known by brute force, for testing searchers.

Each task uses a reduced catalogue (a few hundred complete arrangements at most) and targets made by forward
kinematics of a known arrangement, so at least that one is feasible. `small_task(name)` evaluates every complete
arrangement with the task's evaluator stack and returns

    (module_set, task, optimum_cost, evaluations)

where `evaluations` maps each complete Arrangement to its Evaluation and `optimum_cost` is the cost of the cheapest
feasible one. Results are cached for the test session: the brute force takes a few seconds per task.

The enumeration here is written from the catalogue's connection rule directly, not with the searchers' code nor
`Arrangement.valid_next`, so that it checks them rather than repeats them.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from modsyn.arrangement import Arrangement
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.robot import Robot
from modsyn.task import Box, Target, Task

REDUCED_11 = ["base-up", "base-side", "X5-9", "link-0.25", "link-0.50-twist", "bracket-light-right", "tool"]
REDUCED_16 = ["base-up", "base-side", "X5-9", "X8-16", "link-0.50", "bracket-light-right", "tool"]

# name: (catalogue, modules, n_max, arrangement that makes the targets, joint-angle seed, boxes, payload, evaluators,
#        least |y| of a target)
TASKS = {
    # far targets: the short arms fail the length check
    "reach": ("hebi-11", REDUCED_11, 8,
              "base-up > X5-9 > bracket-light-right > X5-9 > link-0.50-twist > X5-9 > link-0.25 > tool",
              3, (), 0.0, ("casadi-ik",), 0.0),
    # a table just under the base: every base-side mount puts its first actuator into it
    "table": ("hebi-11", REDUCED_11, 8,
              "base-up > X5-9 > bracket-light-right > X5-9 > link-0.50-twist > X5-9 > tool",
              5, (Box((0.0, 0.0, -0.06), (0.6, 0.6, 0.1)),), 0.0, ("casadi-ik",), 0.0),
    # a payload held far to the side of a horizontal first axis (x): an X5-9 there is overloaded
    "torque": ("hebi-16-torque", REDUCED_16, 8,
               "base-side > X8-16 > link-0.50 > X5-9 > link-0.50 > X5-9 > tool",
               11, (), 1.5, ("casadi-ik", "torque"), 0.6),
}
N_TARGETS = 3


def enumerate_complete(module_set) -> list[Arrangement]:
    """Every complete arrangement within n_max, depth first from the catalogue's `follows` rule and module kinds."""
    kinds = [m.kind for m in module_set.modules]
    follows = module_set.follows
    out: list[Arrangement] = []

    def grow(seq):
        last = seq[-1]
        if kinds[last] == "end_effector":
            out.append(Arrangement(module_set, tuple(seq)))
            return
        if len(seq) == module_set.n_max:
            return
        for j in range(len(kinds)):
            if follows[last, j] and kinds[j] != "base":
                grow(seq + [j])

    for b in range(len(kinds)):
        if kinds[b] == "base":
            grow([b])
    return out


def stack_for(names) -> EvaluatorStack:
    reg = registry()
    return EvaluatorStack([reg.evaluator(n) for n in names])


def _fk_targets(arrangement, seed, boxes, payload=0.0, lateral=0.0, n=N_TARGETS):
    """Targets at random configurations of `arrangement` that are free of collision (obstacles included) and within
    its torque limits, tips apart and at least `lateral` from the xz plane."""
    robot = Robot(arrangement)
    checker = robot.collision_checker(boxes)
    lo, hi = robot.chain.lower, robot.chain.upper
    rng = np.random.default_rng(seed)
    targets = []
    for _ in range(10000):
        q = rng.uniform(lo, hi)
        if checker.collides(q):
            continue
        T = robot.fk(q)
        if abs(T[1, 3]) < lateral:
            continue
        if np.any(np.abs(robot.gravity_torques(q, payload)) > robot.chain.peak_torque):
            continue
        if any(np.linalg.norm(T[:3, 3] - t.position) < 0.1 for t in targets):
            continue
        if any(b.contains(T[:3, 3]) for b in boxes):
            continue
        targets.append(Target(T[:3, 3].copy(), T[:3, 2].copy()))
        if len(targets) == n:
            return tuple(targets)
    raise RuntimeError(f"no {n} collision-free targets for {arrangement}")


@lru_cache(maxsize=None)
def small_task_setup(name: str):
    """(module_set, task, evaluator names) without the brute force."""
    set_name, modules, n_max, maker, seed, boxes, payload, evaluators, lateral = TASKS[name]
    ms = registry().module_set(set_name).subset(modules, name=f"{set_name}-{name}", n_max=n_max)
    targets = _fk_targets(Arrangement.parse(ms, maker), seed, boxes, payload, lateral)
    task = Task(targets, boxes=boxes, payload=payload, name=f"small-{name}", module_set=ms.name)
    return ms, task, evaluators


@lru_cache(maxsize=None)
def small_task(name: str):
    """(module_set, task, optimum_cost, {arrangement: evaluation}) by evaluating every complete arrangement."""
    ms, task, evaluators = small_task_setup(name)
    stack = stack_for(evaluators)
    evaluations = {a: stack.evaluate(a, task) for a in enumerate_complete(ms)}
    feasible = [ev.cost for ev in evaluations.values() if ev.feasible]
    if not feasible:
        raise RuntimeError(f"small task {name}: no feasible arrangement, the brute force has no optimum")
    return ms, task, min(feasible), evaluations
