"""Per-target reach over every robot a search evaluates: python pertarget.py KIT TASKFILE METHOD SECONDS"""
import sys, collections
from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import Task

reg = registry(); ms = reg.module_set(sys.argv[1])
task = Task.load(sys.argv[2])
stack = EvaluatorStack([reg.evaluator(e) for e in default_evaluators(ms, task)])
orig = stack.evaluate; reached = collections.Counter(); fails = collections.defaultdict(collections.Counter); n = [0]; best=[0]
def ev(arr, task, **kw):
    e = orig(arr, task, **kw); n[0] += 1; best[0] = max(best[0], e.n_reached)
    for i, t in enumerate(e.targets):
        if t.reached: reached[i] += 1
        else: fails[i][t.failure] += 1
    return e
stack.evaluate = ev
meth = sys.argv[3]
if meth == 'genetic':
    r = search(task, ms, reg.searcher("genetic"), stack, None, Budget(float(sys.argv[4]), None, True))
else:
    r = search(task, ms, reg.searcher("best-first", dives=True), stack, reg.heuristic("dqn", weights="universal"), Budget(float(sys.argv[4]), None, True))
print(sys.argv[2], meth, "found", r.first_feasible is not None, "evals", n[0], "best n_reached", best[0])
for i, t in enumerate(task.targets):
    print(i, [round(float(x),3) for x in t.position] if hasattr(t,'position') else t, "reached", reached[i], dict(fails[i]))
