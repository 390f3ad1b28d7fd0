"""The per-catalogue network (and the shipped universal one) on a warm-start run's validation tasks, searched as the
run's validation searches (best-first, dives as the run's file asks, its evaluation budget, the run's IK seed), with
this code's IK: python ownval.py RUN_DIR (session 15)"""
import json
import statistics
import sys
from pathlib import Path

import numpy as np

from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import random_task

run = Path(sys.argv[1])
rec = json.loads((run / "last.json").read_text())
cfg = rec["config"]
reg = registry()
ms = reg.module_set(cfg["module_set"])
rng = np.random.default_rng(cfg["validation_seed"])  # the run's validation sets, regenerated
tasks = [random_task(rng, cfg["validation_targets"], cfg["max_obstacles"], name=f"validation-{i}")
         for i in range(cfg["validation_count"])]
for name in (ms.name, "universal"):
    h = reg.heuristic("dqn", weights=name)
    firsts = []
    for task in tasks:
        stack = EvaluatorStack([reg.evaluator("casadi-ik", seed=cfg["seed"])]
                               + ([reg.evaluator("torque")] if "torque" in ms.checks else []))
        r = search(task, ms, reg.searcher("best-first", probe=False, dives=rec.get("dives", False)), stack, h,
                   Budget(None, cfg["validation_evaluations"]))
        if r.first_feasible:
            firsts.append(r.first_feasible.evaluations)
    print(ms.name, name, f"{len(firsts)}/{len(tasks)}", round(statistics.mean(firsts), 3) if firsts else "-")
print("run validations:", [(v["episodes"], v["found"], round(v["evaluations_to_first"], 3))
                           for v in rec["stats"]["validations"]])
