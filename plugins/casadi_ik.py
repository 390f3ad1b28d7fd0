"""`casadi-ik`: the reach function of eq. (3)-(4) with joint limits, self-collision and obstacle collision.

All targets x restarts of a robot are solved as one batched CasADi call:
1. Levenberg-Marquardt on the pose residual [p_EE - p; w_n (n_EE - n)] from random joint angles, joint limits as
   bounds (projected steps);
2. per target, pose-reached restarts are checked exactly (pinocchio FK + coal) in order of error; the first one
   free of collision wins;
3. targets whose pose solutions all collide get a second batched LM whose residual adds interpenetration depths of
   points along the bodies against the obstacle boxes and against each other (the IK-time approximation of the
   collision constraint), restarted from their pose solutions; coal again has the last word.
"""
from __future__ import annotations

import numpy as np

from modsyn import casadi_chain as cc
from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl

BOX_BUCKETS = (4, 8, 16, 32)  # compiled variants of the collision-aware step, by obstacle count


def _j_max(n: int) -> int:
    return max(7, n)


class CasadiIK:
    name = "casadi-ik"
    description = "batched multi-start Levenberg-Marquardt IK in CasADi; exact collision check with pinocchio + coal"
    options = {
        "iterations": (30, "LM iterations of the pose stage"),
        "collision_iterations": (20, "LM iterations of the collision-aware stage"),
        "restarts": (None, "random restarts per target (default: the task's `restarts`, 16)"),
        "seed": (0, "seed of the restarts (combined with the arrangement, so results do not depend on order)"),
        "body_radius": (0.04, "radius of the IK-time collision points along each body (m)"),
    }

    def __init__(self, registry=None, iterations=30, collision_iterations=20, restarts=None, seed=0,
                 body_radius=0.04):
        self.iterations = int(iterations)
        self.collision_iterations = int(collision_iterations)
        self.restarts = None if restarts is None else int(restarts)
        self.seed = int(seed)
        self.body_radius = float(body_radius)
        self.count = 0

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        self.count += 1
        chain = robot.chain
        n, jm = chain.n_joints, _j_max(chain.n_joints)
        targets = task.target_array
        nt = len(targets)
        R = self.restarts or task.restarts
        w_axis = task.eps_p / np.sqrt(2 * task.eps_n)  # a tolerance-sized axis error weighs like eps_p
        rng = np.random.default_rng([self.seed, *robot.arrangement.indices])
        checker = robot.collision_checker_for(task)

        # stage 1: pose only, every target x restart in one call
        P = np.repeat(cc.problem_params(chain.fixed, chain.lower, chain.upper, targets, jm, w_axis=w_axis), R, axis=1)
        Q0 = np.zeros((jm, nt * R))
        Q0[:n] = rng.uniform(chain.lower[:, None], chain.upper[:, None], (n, nt * R))
        X = self._solve(jm, 0, False, self.iterations, Q0, P)
        Q = X[:n].T.reshape(nt, R, n)

        results = [self._pick(robot, checker, task, targets[i], Q[i]) for i in range(nt)]

        # stage 3: collision-aware refinement where only colliding pose solutions were found
        retry = [i for i, r in enumerate(results) if not r.reached and r.failure == "collision"]
        if retry and n > 0:
            boxes = self._nearby_boxes(task.obstacles, targets[retry])
            nb = next((b for b in BOX_BUCKETS if b >= len(boxes)), BOX_BUCKETS[-1])
            radius = np.full(n + 1, self.body_radius)
            P2 = cc.problem_params(chain.fixed, chain.lower, chain.upper, targets[retry], jm, boxes, nb, w_axis,
                                   radius)
            P2 = np.repeat(P2, R, axis=1)
            Q20 = np.zeros((jm, len(retry) * R))
            Q20[:n] = Q[retry].reshape(-1, n).T
            X2 = self._solve(jm, nb, True, self.collision_iterations, Q20, P2)
            Q2 = X2[:n].T.reshape(len(retry), R, n)
            for k, i in enumerate(retry):
                again = self._pick(robot, checker, task, targets[i], Q2[k])
                if again.reached or again.penetration < results[i].penetration:
                    results[i] = again
        return Evaluation(robot.arrangement, results, task.cost(robot.arrangement), (self.name,))

    @staticmethod
    def _solve(jm, nb, collisions, iterations, Q0, P) -> np.ndarray:
        batch = Q0.shape[1]
        solver = cc.batched_solver(jm, nb, collisions, iterations, batch)
        X0 = np.vstack([Q0, np.full((1, batch), cc.LAMBDA0), P])
        return np.asarray(solver(X0))

    @staticmethod
    def _nearby_boxes(obstacles, targets, limit=BOX_BUCKETS[-1]):
        if len(obstacles) <= limit:
            return list(obstacles)
        # keep the boxes closest to the segments from the base to the targets
        def dist(b):
            c = b.center
            d = []
            for p in targets[:, :3]:
                s = np.clip(c @ p / max(p @ p, 1e-12), 0, 1)
                d.append(np.linalg.norm(c - s * p))
            return min(d)
        return sorted(obstacles, key=dist)[:limit]

    @staticmethod
    def _pick(robot, checker, task, target, Qi) -> TargetResult:
        """Exact check of one target's restarts, best pose error first."""
        p, nvec = target[:3], target[3:]
        data = robot.model.createData()
        scored = []
        for q in Qi:
            T = robot.fk(q, data)
            scored.append((np.linalg.norm(T[:3, 3] - p), 1.0 - float(T[:3, 2] @ nvec), q))
        scored.sort(key=lambda s: s[0] / task.eps_p + s[1] / task.eps_n)
        winner, alternatives, best_colliding = None, [], None
        for ep, ea, q in scored:
            if ep > task.eps_p or ea > task.eps_n:
                break
            if winner is not None:
                alternatives.append(q)  # checked only if a later evaluator rejects the winner
            elif checker.collides(q):
                if best_colliding is None:
                    best_colliding = (ep, ea, q)
            else:
                winner = (ep, ea, q)
        if winner is not None:
            return TargetResult(True, winner[2], winner[0], winner[1], 0.0, alternatives=alternatives)
        if best_colliding is not None:
            ep, ea, q = best_colliding
            return TargetResult(False, q, ep, ea, checker.penetration(q), failure="collision")
        ep, ea, q = scored[0]
        return TargetResult(False, q, ep, ea, checker.penetration(q), failure="unreachable")


@hookimpl
def modsyn_evaluators():
    return [CasadiIK]
