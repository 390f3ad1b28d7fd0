"""Why dives' robots fail on a kit: failure reasons of the first failing target of each evaluated robot (dev tasks)."""
import sys, collections, numpy as np
from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import random_task
kit, weights, count, evals = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
reg = registry(); ms = reg.module_set(kit)
rng = np.random.default_rng(99)
tasks = [random_task(rng, 10, 10, name=f"dev-{i}") for i in range(count)]
h = reg.heuristic("dqn", weights=weights)
total = collections.Counter(); joints = collections.Counter()
class Rec(EvaluatorStack):
    def evaluate(self, a, task, deadline=None, fail_fast=None):
        r = super().evaluate(a, task, deadline, fail_fast)
        if not r.feasible:
            reasons = [t.failure for t in r.targets if not t.reached and t.failure != "skipped"]
            total[reasons[0] if reasons else "?"] += 1
        joints[r.arrangement.n_joints if hasattr(r.arrangement, "n_joints") else 0] += 1
        return r
for i, task in enumerate(tasks):
    stack = Rec([reg.evaluator(e) for e in default_evaluators(ms, task)])
    res = search(task, ms, reg.searcher("best-first", dives=True), stack, h, Budget(20, evals, True))
    f = res.first_feasible
    print(i, "found" if f else "-", f.evaluations if f else stack.evaluations, dict(total), flush=True)
print("failures", dict(total)); print("joints", dict(joints))
