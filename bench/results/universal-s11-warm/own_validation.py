"""The per-catalogue network's score on a warm-start run's validation sets: the run's 12 protocol task sets (seed
2020, 10 targets, up to 10 voxels: the training's `validation_set`), 20 evaluations and 10 s each, Algorithm 1 (the
search its file asks for), IK seeded as the run's validation (seed 3), torque checked where the catalogue asks.

    python bench/results/universal-s11-warm/own_validation.py KIT [COUNT]
"""
import statistics
import sys

import numpy as np

from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import random_task

kit, count = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 12
reg = registry()
ms = reg.module_set(kit)
rng = np.random.default_rng(2020)
tasks = [random_task(rng, 10, 10, name=f"validation-{i}") for i in range(count)]
heuristic = reg.heuristic("dqn", weights=kit)
firsts = []
for task in tasks:
    stack = EvaluatorStack([reg.evaluator("casadi-ik", seed=3)] + ([reg.evaluator("torque")] if "torque" in ms.checks
                                                                    else []))
    r = search(task, ms, reg.searcher("best-first", probe=False, dives=False), stack, heuristic, Budget(10.0, 20))
    if r.first_feasible:
        firsts.append(r.first_feasible.evaluations)
print(f"{kit}: {len(firsts)}/{count} found, {statistics.mean(firsts):.2f} evaluations to first (mean)")
