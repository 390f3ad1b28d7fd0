"""`ha-nlp`, after Ha et al. 2018: score a partial robot by how close its distal frame can get to each target.

For each child A and target i, a small NLP (solved in CasADi, batched over children x targets x restarts) gives
d_i = min_q ||p_distal(A, q) - p_i|| with joint limits as bounds (position only; for a complete child, the tool tip
and the tool axis as in the reach function). Obstacles are ignored, as in the original. Two readings of the paper:

`form=cost-to-go` (the default): what the remaining modules must still cost. Any completion must append at least
d_i - eps_p of module offsets (the tip moves at most the sum of the appended offsets from the distal frame), and
`modsyn.bounds` knows the least cost of a completion that appends a given offset from the modules that can follow
A's last one within n_max. So, per target, g_i(A) = that least cost for d_i - eps_p, and

    h(A) = -(cost(A) + w * max_i g_i(A) + c * sum_i max(0, d_i - r_rem(A))) + depth * len(A)

With w = 1 the estimate is admissible (cost(A) + max_i g_i never exceeds the cost of a feasible completion, up to
the NLP's own misses); w > 1 weights the shortfall, as weighted A* does, to reach complete robots sooner; `depth`
breaks near-ties toward deeper nodes, greedily. A target no completion can reach (d_i beyond r_rem, the largest
offset the remaining modules can add) costs the most expensive completion plus c per metre beyond.

`form=shortfall` (the bound-faithful form used before): h(A) = -(cost(A) + c * sum_i max(0, d_i - r_rem(A))). With
n_max 16, r_rem after `base-up > X5-9` is 3.75 m, beyond every protocol target, so the heuristic reduces to the
partial cost and the search to uniform cost (measured: no complete robot evaluated on 10-target sets in 20 s).

c (default 1 per metre) puts a metre of shortfall on the scale of the cost weights (a 7-joint HEBI arm costs ~0.6).
"""
from __future__ import annotations

import numpy as np

from modsyn import casadi_chain as cc
from modsyn.bounds import Completions, remaining_reach
from modsyn.chain import Chain
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, at_least, between, one_of


class HaNLP(Configurable):
    name = "ha-nlp"
    description = "Ha et al. 2018: per-target NLP of the partial robot's closest approach (CasADi), obstacles ignored"
    options = {
        "form": Option("cost-to-go", str, "cost-to-go (least cost of the modules that must still follow) | "
                                          "shortfall (the bound-faithful form)", one_of("cost-to-go", "shortfall")),
        "w": Option(2.0, float, "weight of the cost-to-go estimate (1: admissible)", between(0.0, 1e3)),
        "depth": Option(1e-3, float, "tie-break toward deeper nodes: h gains this per module", between(0.0, 1.0)),
        "c": Option(1.0, float, "weight of a metre of reach shortfall", between(0.0, 1e6)),
        "restarts": Option(4, int, "random restarts of each per-target NLP", between(1, 1024)),
        "iterations": Option(20, int, "Levenberg-Marquardt iterations of each NLP", between(1, 10_000)),
        "seed": Option(0, int, "seed of the restarts", at_least(0)),
    }

    def __init__(self, registry=None, *, form, w, depth, c, restarts, iterations, seed):
        # typed and checked by the option table
        self.form, self.w, self.depth, self.c = form, w, depth, c
        self.restarts, self.iterations, self.seed = restarts, iterations, seed

    @staticmethod
    def remaining_reach(arrangement) -> float:
        """Largest sum of module offsets that the slots left can still add, ending with an end-effector (the core's
        dynamic programming over the connection rule); by the triangle inequality it bounds the extra reach."""
        return remaining_reach(arrangement)

    def prepare(self, module_set, task) -> None:
        cc.batched_solver(7, 0, False, self.iterations, 1)

    def distances(self, children, task) -> np.ndarray:
        """d[child, target]: closest approach of each child's distal frame to each target."""
        targets = task.target_array
        nt, R = len(targets), self.restarts
        w_axis = task.eps_p / np.sqrt(2 * task.eps_n)
        chains = [Chain.of(c) for c in children]
        jm = max(7, max(ch.n_joints for ch in chains))
        rng = np.random.default_rng([self.seed, *children[0].indices])
        cols_P, cols_Q = [], []
        for child, ch in zip(children, chains):
            P = cc.problem_params(ch.fixed, ch.lower, ch.upper, targets, jm, w_axis=w_axis if child.complete else 0.0)
            cols_P.append(np.repeat(P, R, axis=1))
            Q = np.zeros((jm, nt * R))
            Q[:ch.n_joints] = rng.uniform(ch.lower[:, None], ch.upper[:, None], (ch.n_joints, nt * R))
            cols_Q.append(Q)
        P, Q0 = np.hstack(cols_P), np.hstack(cols_Q)
        batch = P.shape[1]
        X0 = np.vstack([Q0, np.full((1, batch), cc.LAMBDA0), P])
        X = np.asarray(cc.batched_solver(jm, 0, False, self.iterations, batch)(X0))
        fk = cc.fk_function(jm).map(batch)
        p, n, _ = fk(X[:jm], P[:12 * (jm + 1)])
        p, n = np.asarray(p), np.asarray(n)
        d = np.linalg.norm(p - P[12 * (jm + 1):12 * (jm + 1) + 3], axis=0)
        complete = np.repeat([c.complete for c in children], nt * R)
        axis_err = 1.0 - np.sum(n * P[12 * (jm + 1) + 3:12 * (jm + 1) + 6], axis=0)
        d = d + np.where(complete, axis_err * task.eps_p / task.eps_n, 0.0)
        return d.reshape(len(children), nt, R).min(axis=2)

    def score(self, parent, children, task) -> np.ndarray:
        task = task.in_base_frame()  # the NLP knows robots at the origin
        d = self.distances(children, task)
        r_rem = np.array([self.remaining_reach(c) for c in children])
        shortfall = np.maximum(0.0, d - r_rem[:, None]).sum(axis=1)
        cost = np.array([task.cost(c) for c in children])
        if self.form == "shortfall":
            return -(cost + self.c * shortfall)
        dp = Completions.of(children[0].module_set)
        togo = np.zeros(len(children))
        for k, child in enumerate(children):
            last, n = child.indices[-1], len(child)
            costs = dp.frontier(last, n, task.w_joints, task.w_mass)[1]
            most = costs[-1] if costs else 0.0
            g = [dp.least_cost(last, n, task.w_joints, task.w_mass, di - task.eps_p) for di in d[k]]
            togo[k] = max(gi if np.isfinite(gi) else most for gi in g)
        return -(cost + self.w * togo + self.c * shortfall) + self.depth * np.array([len(c) for c in children])


@hookimpl
def modsyn_heuristics():
    return [HaNLP]
