"""`ha-nlp`, after Ha et al. 2018: score a partial robot by how close its distal frame can get to each target.

For each child A and target i, a small NLP (solved in CasADi, batched over children x targets x restarts) gives
d_i = min_q ||p_distal(A, q) - p_i|| with joint limits as bounds (position only; for a complete child, the tool tip
and the tool axis as in the reach function). Obstacles and torques are ignored, as in the original. Two readings of
the paper, whose text (and Whitman et al.'s) gives the NLP but not the exact estimate built on it:

`form=cost-to-go` (the default, the strongest reading we found that keeps to it): what the remaining modules must
still cost. Any completion must append at least d_i - eps_p of module offsets (the tip moves at most the sum of the
appended offsets from the distal frame), and `modsyn.bounds` knows the least cost of a completion that appends a given
offset from the modules that can still follow A's last one within n_max: a per-target remaining-reach bound. So, per
target, g_i(A) = that least cost for d_i - eps_p, and

    h(A) = -(cost(A) + w * max_i g_i(A) + c * sum_i max(0, d_i - r_rem(A)) + pull * mean_i max(0, d_i - eps_p))
           + depth * len(A)

With w = 1 (and pull = 0) the estimate is admissible (cost(A) + max_i g_i never exceeds the cost of a feasible
completion, up to the NLP's own misses); w > 1 weights it, as weighted A* does, to reach complete robots sooner;
`depth` breaks ties toward deeper nodes, greedily (g_i is a step function of d_i, so plateaus of equal h are common and
the open set pops ties oldest first); `pull` is an optional continuous tie-break within a plateau. A target no
completion can reach (d_i beyond r_rem, the largest offset the remaining modules can add) costs the most expensive
completion plus c per metre beyond.

The NLP of a child starts one restart per target from its parent's best solution (a new joint at 0), the others at
random (`warm`): a child then does about as well as its parent, so d_i does not jump up and down along a branch with
the luck of the restarts, and the search follows a branch that is closing in.

Calibrated (bench/ha_calibration.py: 10 protocol sets of seed 4242, hebi-11, 1500 expansions, CPU seconds; BENCHMARKS.md
"Ha et al. 2018 as measured"): the admissible w = 1 solves 2 of 10 sets, w = 2 9 of 10 (w = 4 no more); warm starts
cut the mean CPU time to first from 1.60 s to 1.06 s, depth 0.02 (against 1e-3) to 0.70 s, hence the defaults w = 2,
depth = 0.02, warm = true, pull = 0. The shortfall form solves none.

`form=shortfall` (the bound-faithful form used before): h(A) = -(cost(A) + c * sum_i max(0, d_i - r_rem(A))). With
n_max 16, r_rem after `base-up > X5-9` is 3.75 m, beyond every protocol target, so the heuristic reduces to the
partial cost and the search to uniform cost (measured: no complete robot evaluated on 10-target sets).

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
        "depth": Option(0.02, float, "tie-break toward deeper nodes: h gains this per module", between(0.0, 1.0)),
        "c": Option(1.0, float, "weight of a metre of reach shortfall", between(0.0, 1e6)),
        "restarts": Option(4, int, "random restarts of each per-target NLP", between(1, 1024)),
        "iterations": Option(20, int, "Levenberg-Marquardt iterations of each NLP", between(1, 10_000)),
        "seed": Option(0, int, "seed of the restarts", at_least(0)),
        "warm": Option(True, bool, "start one restart of each child's NLP from its parent's solution"),
        "pull": Option(0.0, float, "weight of a metre of mean distance to the targets (a tie-break within a "
                                   "cost-to-go plateau)", between(0.0, 1e3)),
    }

    def __init__(self, registry=None, *, form, w, depth, c, restarts, iterations, seed, warm, pull):
        # typed and checked by the option table
        self.form, self.w, self.depth, self.c = form, w, depth, c
        self.restarts, self.iterations, self.seed = restarts, iterations, seed
        self.warm, self.pull = warm, pull
        self._solutions: dict[tuple, np.ndarray] = {}  # node indices -> best q per target (the warm starts)
        self._task_key = None
        self._fk: dict[int, object] = {}

    @staticmethod
    def remaining_reach(arrangement) -> float:
        """Largest sum of module offsets that the slots left can still add, ending with an end-effector (the core's
        dynamic programming over the connection rule); by the triangle inequality it bounds the extra reach."""
        return remaining_reach(arrangement)

    def prepare(self, module_set, task) -> None:
        cc.batched_solver(7, 0, False, self.iterations, 1)
        self._fk_of(7)

    def _fk_of(self, jm: int):
        # one compiled FK per joint count: building its graph anew at every expansion cost a fifth of the search
        if jm not in self._fk:
            self._fk[jm] = cc.compiled(cc.fk_function(jm))
        return self._fk[jm]

    def _warm_starts(self, task, module_set) -> dict:
        """The parents' solutions, for this task and catalogue only (a heuristic object may serve many searches)."""
        key = (task.target_array.tobytes(), module_set.name, len(module_set))
        if key != self._task_key:
            self._solutions, self._task_key = {}, key
        return self._solutions

    def distances(self, children, task) -> np.ndarray:
        """d[child, target]: closest approach of each child's distal frame to each target."""
        targets = task.target_array
        nt, R = len(targets), self.restarts
        w_axis = task.eps_p / np.sqrt(2 * task.eps_n)
        chains = [Chain.of(c) for c in children]
        jm = max(7, max(ch.n_joints for ch in chains))
        rng = np.random.default_rng([self.seed, *children[0].indices])
        solutions = self._warm_starts(task, children[0].module_set)
        parent = solutions.get(children[0].indices[:-1]) if self.warm else None
        cols_P, cols_Q = [], []
        for child, ch in zip(children, chains):
            P = cc.problem_params(ch.fixed, ch.lower, ch.upper, targets, jm, w_axis=w_axis if child.complete else 0.0)
            cols_P.append(np.repeat(P, R, axis=1))
            Q = np.zeros((jm, nt * R))
            Q[:ch.n_joints] = rng.uniform(ch.lower[:, None], ch.upper[:, None], (ch.n_joints, nt * R))
            if parent is not None:
                # restart 0 of each target keeps the parent's joints (a new joint starts at 0): the child can
                # then do at least about as well as its parent, whatever the random restarts find
                k = parent.shape[1]
                Q[:k, ::R] = np.clip(parent.T, ch.lower[:k, None], ch.upper[:k, None])
                Q[k:ch.n_joints, ::R] = np.clip(0.0, ch.lower[k:, None], ch.upper[k:, None])
            cols_Q.append(Q)
        P, Q0 = np.hstack(cols_P), np.hstack(cols_Q)
        batch = P.shape[1]
        X0 = np.vstack([Q0, np.full((1, batch), cc.LAMBDA0), P])
        X = cc.call(cc.batched_solver(jm, 0, False, self.iterations, batch), X0)[0]
        fk = self._fk_of(jm).map(batch)
        p, n, _ = fk(X[:jm], P[:12 * (jm + 1)])
        p, n = np.asarray(p), np.asarray(n)
        d = np.linalg.norm(p - P[12 * (jm + 1):12 * (jm + 1) + 3], axis=0)
        complete = np.repeat([c.complete for c in children], nt * R)
        axis_err = 1.0 - np.sum(n * P[12 * (jm + 1) + 3:12 * (jm + 1) + 6], axis=0)
        d = (d + np.where(complete, axis_err * task.eps_p / task.eps_n, 0.0)).reshape(len(children), nt, R)
        best = d.argmin(axis=2)
        Xq = X[:jm].reshape(jm, len(children), nt, R)
        for k, (child, ch) in enumerate(zip(children, chains)):
            if not child.complete:
                q = Xq[:ch.n_joints, k, np.arange(nt), best[k]]  # (joints, targets)
                solutions[child.indices] = np.ascontiguousarray(q.T)
        return d.min(axis=2)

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
        pull = self.pull * np.maximum(0.0, d - task.eps_p).mean(axis=1)
        return -(cost + self.w * togo + self.c * shortfall + pull) + self.depth * np.array([len(c) for c in children])


@hookimpl
def modsyn_heuristics():
    return [HaNLP]
