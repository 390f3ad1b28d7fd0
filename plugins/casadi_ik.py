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

import zlib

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
        "seed": (0, "seed of the restarts (combined with the module names, so results do not depend on order)"),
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

    def prepare(self, module_set, task) -> None:
        """Build (and on a new machine compile) the CasADi steps this task can need, before any clock starts."""
        jm = _j_max(0)  # the common size; arms of more than 7 joints build theirs when they come
        cc.batched_solver(jm, 0, False, self.check_every, 1)
        n_boxes = len(task.obstacles)
        for nb in BOX_BUCKETS:
            cc.batched_solver(jm, nb, True, self.collision_iterations, 1)
            if nb >= n_boxes:
                break

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        return self.evaluate_many([(robot, task)])[0]

    def evaluate_many(self, pairs) -> list[Evaluation]:
        """Evaluate several (robot, task) pairs in the same batched calls (the DQN's training episodes)."""
        self.count += len(pairs)
        jm = _j_max(max(robot.n_joints for robot, _ in pairs))
        items, P_cols, X_cols = [], [], []  # an item is one (pair, target); it owns R consecutive columns
        for k, (robot, task) in enumerate(pairs):
            chain, n = robot.chain, robot.n_joints
            R = self.restarts or task.restarts
            targets = task.target_array
            P = cc.problem_params(chain.fixed, chain.lower, chain.upper, targets, jm, w_axis=self._w_axis(task))
            # seeded by module names, so a robot gets the same restarts whichever catalogue it comes from
            rng = np.random.default_rng([self.seed, zlib.crc32(str(robot.arrangement).encode())])
            Q = np.zeros((jm, len(targets) * R))
            Q[:n] = rng.uniform(chain.lower[:, None], chain.upper[:, None], (n, len(targets) * R))
            for i in range(len(targets)):
                start = sum(c.shape[1] for c in X_cols) + i * R
                items.append((k, i, np.arange(start, start + R)))
            P_cols.append(np.repeat(P, R, axis=1))
            X_cols.append(Q)
        X = np.vstack([np.hstack(X_cols), np.full((1, sum(c.shape[1] for c in X_cols)), cc.LAMBDA0),
                       np.hstack(P_cols)])
        checkers = [robot.collision_checker_for(task) for robot, task in pairs]
        results: dict = {}

        def pick(item, Xs):
            k, i, _ = item
            robot, task = pairs[k]
            return self._pick(robot, checkers[k], task, task.target_array[i], Xs[:robot.n_joints].T)

        # stage 1: pose only; items drop out once a restart reaches their target without collision
        open_items, done = list(items), 0
        while open_items and done < self.iterations:
            chunk = min(self.check_every, self.iterations - done)
            cols = np.concatenate([it[2] for it in open_items])
            X[:, cols] = self._run(jm, 0, False, chunk, X[:, cols])
            done += chunk
            for it in open_items:
                results[it[:2]] = pick(it, X[:, it[2]])
            open_items = [it for it in open_items if not results[it[:2]].reached]

        # stage 2: collision-aware refinement of the closest pose solutions of targets whose solutions all collide
        retry = [it for it in open_items if results[it[:2]].failure == "collision" and pairs[it[0]][0].n_joints > 0]
        if retry:
            starts, P2_cols, near = [], [], []
            for k, i, cols in retry:
                robot, task = pairs[k]
                K = min(self.collision_restarts, len(cols))
                best = cols[self._closest(robot, task, task.target_array[i], X[:robot.n_joints, cols], K)]
                starts.append(best)
                near.append(self._nearby_boxes(robot, task.obstacles, X[:robot.n_joints, best].T))
            nb = next(b for b in BOX_BUCKETS if b >= max(len(b_) for b_ in near))
            for (k, i, cols), best, boxes in zip(retry, starts, near):
                robot, task = pairs[k]
                chain = robot.chain
                P2 = cc.problem_params(chain.fixed, chain.lower, chain.upper, task.target_array[i:i + 1], jm, boxes,
                                       nb, self._w_axis(task), np.full(robot.n_joints + 1, self.body_radius))
                P2_cols.append(np.repeat(P2, len(best), axis=1))
            X2 = np.vstack([X[:jm, np.concatenate(starts)], np.full((1, sum(map(len, starts))), cc.LAMBDA0),
                            np.hstack(P2_cols)])
            X2 = self._run(jm, nb, True, self.collision_iterations, X2)
            offset = 0
            for it, best in zip(retry, starts):
                again = pick(it, X2[:, offset:offset + len(best)])
                offset += len(best)
                if again.reached or again.penetration < results[it[:2]].penetration:
                    results[it[:2]] = again
        return [Evaluation(robot.arrangement, [results[(k, i)] for i in range(len(task.targets))],
                           task.cost(robot.arrangement), (self.name,)) for k, (robot, task) in enumerate(pairs)]

    @staticmethod
    def _w_axis(task) -> float:
        return task.eps_p / np.sqrt(2 * task.eps_n)  # a tolerance-sized axis error weighs like eps_p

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
