"""Does the network tell robots that reach a target from those that fail it? python auc.py KIT TASKFILE WEIGHTS SECONDS
Robots from genetic (broad) and dives; per target: AUC of the terminal Q_i between reached and failed."""
import sys, collections
import numpy as np
from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.task import Task
from modsyn.arrangement import Arrangement
reg = registry(); ms = reg.module_set(sys.argv[1]); task = Task.load(sys.argv[2])
heur = reg.heuristic("dqn", weights=sys.argv[3])
recs = []
for meth in ("genetic", "dives"):
    stack = EvaluatorStack([reg.evaluator(e) for e in default_evaluators(ms, task)])
    orig = stack.evaluate
    def ev(arr, task, **kw):
        e = orig(arr, task, **kw)
        recs.append((meth, arr, [(t.reached, t.failure) for t in e.targets])); return e
    stack.evaluate = ev
    s = reg.searcher("genetic") if meth == "genetic" else reg.searcher("best-first", dives=True)
    search(task, ms, s, stack, None if meth == "genetic" else heur, Budget(float(sys.argv[4]), None, True))
net = heur.network(ms, task)
def auc(pos, neg):
    if not pos or not neg: return None
    p, n = np.array(pos)[:, None], np.array(neg)[None]
    return float(((p > n) + 0.5 * (p == n)).mean())
per = collections.defaultdict(lambda: ([], []))
for meth, arr, outs in recs:
    parent = arr.parent() if hasattr(arr, "parent") else None
    idx = arr.indices
    par = Arrangement(ms, idx[:-1]) if parent is None else parent
    q = net.q_values(par, task, mask=False)[:, idx[-1]]
    for i, (r, f) in enumerate(outs):
        if f == "skipped": continue
        per[i][0 if r else 1].append(q[i])
for i in sorted(per):
    pos, neg = per[i]
    print(i, "reached", len(pos), "failed", len(neg), "AUC", auc(pos, neg), "meanQ reached/failed",
          round(float(np.mean(pos)), 3) if pos else None, round(float(np.mean(neg)), 3) if neg else None)
print(collections.Counter(m for m, _, _ in recs))
