"""Are a search's collision failures IK's? python ikcheck.py KIT TASKFILE WEIGHTS SECONDS TARGET
Robots that failed TARGET by collision under the default evaluator, re-solved with more restarts."""
import sys, collections
from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import Task
from dataclasses import replace
reg = registry(); ms = reg.module_set(sys.argv[1]); task = Task.load(sys.argv[2]); ti = int(sys.argv[5])
stack = EvaluatorStack([reg.evaluator(e) for e in default_evaluators(ms, task)])
orig = stack.evaluate; failed = []
def ev(arr, task, **kw):
    e = orig(arr, task, **kw)
    if e.targets[ti].failure == "collision": failed.append(arr)
    return e
stack.evaluate = ev
search(task, ms, reg.searcher("best-first", dives=True), stack, reg.heuristic("dqn", weights=sys.argv[3]), Budget(float(sys.argv[4]), None, True))
one = replace(task, targets=[task.targets[ti]]) if hasattr(task, '__dataclass_fields__') else task
print("collision failures on target", ti, len(failed))
for R, CR, CI in ((16, 8, 20), (128, 32, 20), (512, 64, 60)):
    names = default_evaluators(ms, one)
    evs = [reg.evaluator(n, **({"restarts": R, "collision_restarts": CR, "collision_iterations": CI} if n == "casadi-ik" else {})) for n in names]
    st = EvaluatorStack(evs)
    ok = sum(st.evaluate(a, one).targets[0].reached for a in failed[:40])
    print("restarts", R, "collision_restarts", CR, "iters", CI, "reached", ok, "of", min(40, len(failed)), flush=True)
