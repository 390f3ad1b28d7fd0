"""`casadi-ik`: the reach function of eq. (3)-(4) with joint limits, self-collision and obstacle collision.

All targets x restarts of a robot are solved as one batched CasADi call:
1. Levenberg-Marquardt on the pose residual [p_EE - p; w_n (n_EE - n)] from random joint angles, joint limits as
   bounds (projected steps); every few iterations, per target, the pose-reached restarts are checked exactly
   (pinocchio FK + coal) in order of error and the first one free of collision wins; solved targets stop iterating;
2. targets whose pose solutions all collide get a second batched LM whose residual adds interpenetration depths of
   points along the bodies against the obstacle boxes and against each other (the IK-time approximation of the
   collision constraint), restarted from their pose solutions; coal again has the last word.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from modsyn import casadi_chain as cc
from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl

BOX_BUCKETS = (0, 4, 8, 16, 32)  # compiled variants of the collision-aware step, by obstacle count


def _j_max(n: int) -> int:
    return max(7, n)


class CasadiIK:
    name = "casadi-ik"
    description = "batched multi-start Levenberg-Marquardt IK in CasADi; exact collision check with pinocchio + coal"
    options = {
        "iterations": (30, "LM iterations of the pose stage, at most"),
        "check_every": (8, "pose-stage iterations between checks (reached targets stop iterating)"),
        "collision_iterations": (20, "LM iterations of the collision-aware stage"),
        "restarts": (None, "random restarts per target (default: the task's `restarts`, 16)"),
        "seed": (0, "seed of the restarts (combined with the arrangement, so results do not depend on order)"),
        "collision_restarts": (8, "restarts per target refined by the collision-aware stage (the closest ones)"),
        "body_radius": (0.04, "radius of the IK-time collision points along each body (m)"),
    }

    def __init__(self, registry=None, iterations=30, check_every=8, collision_iterations=20, collision_restarts=8,
                 restarts=None, seed=0, body_radius=0.04):
        self.collision_restarts = int(collision_restarts)
        self.iterations = int(iterations)
        self.check_every = max(1, int(check_every))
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

        # stage 1: pose only, every open target x restart in one call; targets drop out once a restart reaches
        # them without collision, so most of the batch stops after the first check
        P = np.repeat(cc.problem_params(chain.fixed, chain.lower, chain.upper, targets, jm, w_axis=w_axis), R, axis=1)
        X = np.zeros((jm + 1 + P.shape[0], nt * R))
        X[:n] = rng.uniform(chain.lower[:, None], chain.upper[:, None], (n, nt * R))
        X[jm] = cc.LAMBDA0
        X[jm + 1:] = P
        results: list[TargetResult] = [None] * nt  # type: ignore[list-item]
        open_targets = list(range(nt))
        done = 0
        while open_targets and done < self.iterations:
            chunk = min(self.check_every, self.iterations - done)
            cols = np.concatenate([np.arange(i * R, (i + 1) * R) for i in open_targets])
            X[:, cols] = self._run(jm, 0, False, chunk, X[:, cols])
            done += chunk
            for i in open_targets:
                results[i] = self._pick(robot, checker, task, targets[i], X[:n, i * R:(i + 1) * R].T)
            open_targets = [i for i in open_targets if not results[i].reached]

        # stage 2: collision-aware refinement of the pose solutions that reach their target but collide
        retry = [i for i in open_targets if results[i].failure == "collision" and n > 0]
        if retry:
            K = min(self.collision_restarts, R)
            starts = np.hstack([X[:jm, self._closest(robot, task, targets[i], X[:n, i * R:(i + 1) * R], K) + i * R]
                                for i in retry])
            boxes = self._nearby_boxes(robot, task.obstacles, starts[:n].T)
            nb = next(b for b in BOX_BUCKETS if b >= len(boxes))
            P2 = cc.problem_params(chain.fixed, chain.lower, chain.upper, targets[retry], jm, boxes, nb, w_axis,
                                   np.full(n + 1, self.body_radius))
            X2 = np.vstack([starts, np.full((1, starts.shape[1]), cc.LAMBDA0), np.repeat(P2, K, axis=1)])
            X2 = self._run(jm, nb, True, self.collision_iterations, X2)
            for k, i in enumerate(retry):
                again = self._pick(robot, checker, task, targets[i], X2[:n, k * K:(k + 1) * K].T)
                if again.reached or again.penetration < results[i].penetration:
                    results[i] = again
        return Evaluation(robot.arrangement, results, task.cost(robot.arrangement), (self.name,))

    @staticmethod
    def _run(jm, nb, collisions, iterations, X) -> np.ndarray:
        return np.asarray(cc.batched_solver(jm, nb, collisions, iterations, X.shape[1])(X))

    @staticmethod
    def _closest(robot, task, target, Q, k) -> np.ndarray:
        """Indices of the k restarts (columns of Q) with the smallest pose error."""
        data = robot.model.createData()
        err = []
        for q in Q.T:
            T = robot.fk(q, data)
            err.append(np.linalg.norm(T[:3, 3] - target[:3]) / task.eps_p + (1 - T[:3, 2] @ target[3:]) / task.eps_n)
        return np.argsort(err, kind="stable")[:k]

    @staticmethod
    def _nearby_boxes(robot, obstacles, configurations, margin=0.15, limit=BOX_BUCKETS[-1]):
        """The obstacles within `margin` of the joint origins (and tip) of any of the configurations to refine:
        a short refinement cannot meet the others, and each box costs the step function."""
        if not obstacles:
            return []
        data = robot.model.createData()
        pts = []
        for q in configurations:
            pin.framesForwardKinematics(robot.model, data, q)
            pts.extend(data.oMi[j].translation.copy() for j in range(robot.model.njoints))
            pts.append(data.oMf[robot.tip_frame].translation.copy())
        pts = np.array(pts)
        centres = np.array([b.center for b in obstacles])
        halves = np.array([b.size / 2 for b in obstacles])
        gap = np.linalg.norm(np.maximum(np.abs(pts[:, None, :] - centres[None]) - halves[None], 0), axis=2)
        nearest = gap.min(axis=0)
        order = np.argsort(nearest)
        return [obstacles[k] for k in order if nearest[k] < margin][:limit]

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
