"""Per-target census of one task on handmade-6dof: random robots of 4-7 joints (the kit's most: base, seven actuators
each followed by a link or the elbow, gripper), every target evaluated; how often each is reached, and why not.

    python pertarget.py TASK.json COUNT    (session 16: set-049 of `modsyn tasks generate --seed 7`, 150 robots)
"""
import collections
import sys
from pathlib import Path

import numpy as np

from modsyn.arrangement import Arrangement
from modsyn.bounds import Completions
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.robot import Robot
from modsyn.task import Task

reg = registry()
ms = reg.module_set(str(Path(__file__).resolve().parents[2] / "catalogues" / "handmade-6dof.json"))
task = Task.load(sys.argv[1])
completions = Completions(ms)
rng = np.random.default_rng(0)
stack = EvaluatorStack([reg.evaluator("casadi-ik", seed=0)]
                       + ([reg.evaluator("torque")] if "torque" in ms.checks else []))
reached, failures, best = collections.Counter(), collections.defaultdict(collections.Counter), 0
count = int(sys.argv[2])
for _ in range(count):
    a = Arrangement(ms, completions.random_completion(rng, int(rng.integers(4, 8))))
    ev = stack.evaluate_many([(Robot(a), task)])[0]
    best = max(best, sum(t.reached for t in ev.targets))
    for i, t in enumerate(ev.targets):
        if t.reached:
            reached[i] += 1
        else:
            failures[i][t.failure] += 1
print(f"{count} robots; the most targets one reaches: {best}")
for i in range(len(task.targets)):
    print(f"target {i}: reached by {reached[i]}, not: {dict(failures[i])}")
