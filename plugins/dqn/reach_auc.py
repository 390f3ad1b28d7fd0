"""How well reach is predicted on a catalogue: AUC against the IK verdict, over 600 (complete random robot, protocol
target) pairs (60 robots of 3-7 joints, 10 targets each, 0-5 voxels; seed 5), of each named network's Q for the tool
and of the least squares of the universal network's reach inputs (docs/any-kit.md).

    python -m modsyn_plugins.dqn.reach_auc CATALOGUE [WEIGHTS ...]
"""
import sys

import numpy as np

from modsyn.registry import registry
from modsyn.arrangement import random_arrangement, Arrangement
from modsyn.robot import Robot
from modsyn.task import random_task
from modsyn.evaluation import EvaluatorStack
from . import reach
from .features import FEATURES, module_features
from .heuristic import DQNHeuristic


def main(argv: list[str]) -> None:
    reg = registry()
    nets = argv[1:]
    ms = reg.module_set(argv[0])
    rng = np.random.default_rng(5)
    stack = EvaluatorStack([reg.evaluator("casadi-ik", seed=0)]
                           + ([reg.evaluator("torque")] if "torque" in ms.checks else []))
    hs = [DQNHeuristic(weights=w, past_cost=True, combine=None) for w in nets]
    feats = np.array([module_features(m) for m in ms.modules])
    tab = reach.completion_tables(ms)
    ys, qs, ls = [], [[] for _ in nets], [[], []]
    for _ in range(60):
        a = random_arrangement(ms, rng, n_joints=int(rng.integers(3, 8)))
        task = random_task(rng, 10, int(rng.integers(0, 6)))
        ev = stack.evaluate_many([(Robot(a), task)])[0]
        prefix = Arrangement(ms, a.indices[:-1])
        ys += [t.reached for t in ev.targets]
        for h, q in zip(hs, qs):
            q += list(h.q_values(prefix, task)[:, a.indices[-1]])
        for k, arm in enumerate((a.indices, a.indices[:-1])):
            f = np.zeros((10, 16, FEATURES), np.float32)
            f[:, :len(arm)] = feats[list(arm)]
            x = reach.reach_inputs(f, np.full(10, len(arm)), np.full(10, arm[-1]), task.target_array, tab)
            ls[k] += list(-(x[:, 0] + reach.AXIS_WEIGHT * x[:, 1]))
    y = np.array(ys, float)
    def auc(q):
        q = np.array(q); pos, neg = q[y == 1], q[y == 0]
        return (pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean()
    print(ms.name, "pairs", len(y), "reached", round(y.mean(), 3))
    for w, q in zip(nets, qs):
        print(f"  {w[-40:]}: AUC {auc(q):.3f}")
    print(f"  least squares, whole robot: AUC {auc(ls[0]):.3f}; arm without its tool: {auc(ls[1]):.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
