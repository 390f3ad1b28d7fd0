import sys, numpy as np
from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import random_task
kit, weights, idx, evals = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
reg = registry(); ms = reg.module_set(kit)
rng = np.random.default_rng(99)
tasks = [random_task(rng, 10, 10, name=f"dev-{i}") for i in range(idx + 1)]
task = tasks[idx]
h = reg.heuristic("dqn", weights=weights)
class Rec(EvaluatorStack):
    def evaluate(self, a, task, deadline=None, fail_fast=None):
        r = super().evaluate(a, task, deadline, fail_fast)
        print(r.n_reached, [t.failure[:4] for t in r.targets], " ".join(ms.names[k] for k in r.arrangement.indices))
        return r
stack = Rec([reg.evaluator(e) for e in default_evaluators(ms, task)])
search(task, ms, reg.searcher("best-first", dives=True), stack, h, Budget(20, evals, True))
