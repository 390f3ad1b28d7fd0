"""Time one complete-robot evaluation (10 targets x 16 restarts, with obstacles) of 7-joint hebi-11 robots.

    python bench/evaluate.py [--robots 20] [--repeats 5] [--seed 0]

Targets are made by FK of random collision-free joint angles of each robot, in the benchmark protocol's random grid
(0 to 10 occupied voxels, none holding a target or the base), so every target is reachable and the fraction reached
measures the IK itself.
Prints the median and quartiles of the evaluation time and the fraction of targets reached.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from modsyn import Robot, Target, Task
from modsyn.arrangement import random_arrangement
from modsyn.bench import machine_info
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.task import random_task


def fk_task(robot, rng, n_targets=10, max_voxels=10) -> Task:
    """The protocol's random grid (`modsyn.task.random_task`: 0 to `max_voxels` occupied voxels, the base voxel
    free) with targets made by FK of random joint angles, each outside the occupied voxels and collision-free."""
    task = random_task(rng, n_targets, max_voxels)
    grid = task.grid
    checker = robot.collision_checker(list(task.obstacles))
    targets = []
    while len(targets) < n_targets:
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
        T = robot.fk(q)
        if grid.voxel_of(T[:3, 3]) in grid.occupied or checker.collides(q):
            continue
        targets.append(Target(T[:3, 3], T[:3, 2]))
    return task.with_targets(targets)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", default="hebi-11")
    ap.add_argument("--joints", type=int, default=7)
    args = ap.parse_args()
    reg = registry()
    ms = reg.module_set(args.set)
    rng = np.random.default_rng(args.seed)
    stack = EvaluatorStack([reg.evaluator("casadi-ik")])
    warm = random_arrangement(ms, rng, args.joints)
    stack.evaluate(warm, fk_task(Robot(warm), rng))  # compiles (once per machine) and loads the CasADi functions
    times, reached, total = [], 0, 0
    for _ in range(args.robots):
        a = random_arrangement(ms, rng, args.joints)
        task = fk_task(Robot(a), rng)
        for r in range(args.repeats):
            t0 = time.perf_counter()
            ev = stack.evaluate(a, task)
            times.append(time.perf_counter() - t0)
        reached += ev.n_reached
        total += len(ev.targets)
    t = np.array(times) * 1e3
    m = machine_info()
    print(f"machine: {m['processor']}, {m['cpus']} cores, GPU: {m['gpu']} (unused: evaluations run on the CPU)")
    print(f"{args.robots} random {args.joints}-joint {args.set} robots x {args.repeats} repeats, 10 targets x 16 "
          f"restarts, 0 to 10 occupied voxels (the protocol's grids)")
    print(f"evaluation time: median {np.median(t):.1f} ms (quartiles {np.percentile(t, 25):.1f} / "
          f"{np.percentile(t, 75):.1f} ms, max {t.max():.1f} ms)")
    print(f"FK-generated targets reached: {reached}/{total} = {reached / total:.1%}")


if __name__ == "__main__":
    main()
