"""Failure labels of the robots best-first + universal evaluates up to its first feasible robot: python failures.py KIT SEED COUNT SECONDS (session 15, run with the IK of one round, commit 67e7e41)"""
import sys, collections
import numpy as np
from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import random_task

reg = registry(); ms = reg.module_set(sys.argv[1])
rng = np.random.default_rng(int(sys.argv[2]))
tasks = [random_task(rng) for _ in range(int(sys.argv[3]))]
total = collections.Counter(); per = []
for i, task in enumerate(tasks):
    stack = EvaluatorStack([reg.evaluator(e) for e in default_evaluators(ms, task)])
    orig = stack.evaluate; c = collections.Counter()
    def ev(arr, task, _o=orig, _c=c, **kw):
        e = _o(arr, task, **kw)
        labels = [t.failure for t in e.targets if not t.reached and t.failure not in ("skipped", "time")]
        _c["feasible" if e.feasible else "+".join(sorted(set(labels))) or "none"] += 1
        return e
    stack.evaluate = ev
    r = search(task, ms, reg.searcher("best-first"), stack, reg.heuristic("dqn", weights="universal"), Budget(float(sys.argv[4]), None, True))
    total.update(c)
    print(i, "found" if r.feasible else "none", r.evaluations, dict(c), flush=True)
print("total", dict(total))
