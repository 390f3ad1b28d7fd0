"""`casadi-ik`: the reach function of eq. (3)-(4) with joint limits, self-collision and obstacle collision.

All targets x restarts of a robot are solved in batched CasADi calls (of at most CHUNK_COLUMNS restarts each, the
clock checked between them when a deadline is given):
1. Levenberg-Marquardt on the pose residual [p_EE - p; w_n (n_EE - n)] (for a full-pose target, [p_EE - p;
   w_r (n_EE - n); w_r (x_EE - x)]: `modsyn.casadi_chain`) from random joint angles, joint limits as
   bounds (projected steps); every few iterations, per target, the pose-reached restarts are checked exactly
   (pinocchio FK + coal) in order of error and the first one free of collision that the stack's later pose checks
   accept (`refusal`, e.g. torque limits) wins; solved targets stop iterating;
2. targets whose pose solutions all collide get a second batched LM whose residual adds interpenetration depths of
   points along the bodies against the obstacle boxes and against each other (the IK-time approximation of the
   collision constraint), restarted from their pose solutions; coal again has the last word;
3. targets still not reached get `retry_restarts` fresh random restarts through stages 1 and 2 (a second round):
   16 restarts miss solutions that more find, and a reached target pays nothing for the second round. With
   `retry_missing` only a robot whose first round missed at most that many targets gets it: a search that scores
   every target of every robot (genetic) then pays for it only on the robots it can make feasible.
"""
from __future__ import annotations

import time
import zlib
from collections import Counter
from dataclasses import replace

import numpy as np
import pinocchio as pin

from modsyn import casadi_chain as cc
from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, at_least, between
from modsyn.taskfile import MAX_SOLVES

BOX_BUCKETS = (0, 4, 8, 16, 32)  # compiled variants of the collision-aware step, by obstacle count
CHUNK_COLUMNS = 1024  # restarts solved per batched call at most: bounds memory and the time between clock checks


def _j_max(n: int) -> int:
    return max(7, n)


class CasadiIK(Configurable):
    name = "casadi-ik"
    description = "batched multi-start Levenberg-Marquardt IK in CasADi; exact collision check with pinocchio + coal"
    options = {
        "iterations": Option(30, int, "LM iterations of the pose stage, at most", between(1, 10_000)),
        "check_every": Option(8, int, "pose-stage iterations between checks (reached targets stop iterating)",
                              between(1, 10_000)),
        "collision_iterations": Option(20, int, "LM iterations of the collision-aware stage", between(0, 10_000)),
        "restarts": Option(None, int, "random restarts per target (default: the task's `restarts`, 16)",
                           between(1, 1024)),
        "seed": Option(0, int, "seed of the restarts (combined with the module names, so results do not depend on "
                               "order)", at_least(0)),
        "collision_restarts": Option(8, int, "restarts per target refined by the collision-aware stage (the closest "
                                             "ones)", between(1, 1024)),
        "body_radius": Option(0.04, float, "radius of the IK-time collision points along each body (m)",
                              between(0.0, 0.5)),
        "retry_restarts": Option(48, int, "fresh restarts, through both stages again, for a target the first ones "
                                          "did not reach (0: none)", between(0, 1024)),
        "retry_missing": Option(None, int, "the second round only for a robot whose first round missed at most this "
                                           "many targets (default: any)", between(0, 1_000_000)),
        "pose_checks": Option(True, bool, "pick only solutions the stack's later pose checks accept (torque limits); "
                                          "false: the first collision-free one (the choice before this option)"),
    }

    def __init__(self, registry=None, *, iterations, check_every, collision_iterations, collision_restarts, restarts,
                 seed, body_radius, pose_checks, retry_restarts, retry_missing):
        # typed, checked and defaulted by the option table (Configurable)
        self.iterations, self.check_every, self.collision_iterations = iterations, check_every, collision_iterations
        self.collision_restarts, self.restarts, self.seed = collision_restarts, restarts, seed
        self.body_radius, self.pose_checks, self.retry_restarts = body_radius, pose_checks, retry_restarts
        self.retry_missing = retry_missing

    def prepare(self, module_set, task) -> None:
        """Build (and on a new machine compile) the CasADi steps this task can need, before any clock starts."""
        jm = _j_max(0)  # the common size; arms of more than 7 joints build theirs when they come
        cc.batched_solver(jm, 0, False, self.check_every, 1)
        n_boxes = len(task.obstacles)
        for nb in BOX_BUCKETS:
            cc.batched_solver(jm, nb, True, self.collision_iterations, 1)
            if nb >= n_boxes:
                break

    def evaluate(self, robot, task, previous=None, deadline=None, fail_fast=None, refusal=None) -> Evaluation:
        return self.evaluate_many([(robot, task)], deadline, fail_fast, refusal)[0]

    def evaluate_many(self, pairs, deadline=None, fail_fast=None, refusal=None) -> list[Evaluation]:
        """Evaluate several (robot, task) pairs in the same batched calls (the DQN's training episodes).

        The targets are solved in chunks of at most CHUNK_COLUMNS restarts, so that memory and the time between two
        looks at the clock stay bounded whatever the number of targets. Past `deadline` (a time.perf_counter()
        value) the targets not yet solved are not reached (failure "time") and the evaluations are incomplete.

        `fail_fast` (one pair only): target indices, most likely to fail first. The targets are solved in that
        order in groups of 1, 2, 4, ... and the evaluation stops after the first group with a target not reached;
        the targets after it are not attempted (failure "skipped"). A target's restarts and iterations do not depend
        on which others share its batch, so the verdict (feasible or not) is the full evaluation's, at a fraction of
        its cost when the first target tried fails.

        `refusal(robot, task, q) -> str` (the stack's later pose checks, `modsyn.interfaces.PoseCheck`): a solution
        it refuses does not win; a target whose collision-free solutions it all refuses fails by its answer."""
        if fail_fast is not None and len(pairs) != 1:
            raise ValueError("casadi-ik: fail_fast evaluates one robot")
        if not self.pose_checks:
            refusal = None
        pairs = [(robot.for_task(task), task) for robot, task in pairs]  # at the task's base pose
        jm = _j_max(max(robot.n_joints for robot, _ in pairs))
        items, Qs, Ps = [], [], []  # an item is one (pair k, target i, restarts R): columns i*R..(i+1)*R of Qs[k]
        for k, (robot, task) in enumerate(pairs):
            chain, n = robot.chain, robot.n_joints
            R = task.restarts if self.restarts is None else self.restarts
            if R * len(task.targets) > MAX_SOLVES:  # the restarts of one robot are drawn at once: bound their memory
                raise ValueError(f"casadi-ik: {len(task.targets)} targets x {R} restarts is more than {MAX_SOLVES:,} "
                                 "IK problems per robot (lower the restarts option)")
            targets = cc.target_rows(task.targets, self._w_rot(task))
            Ps.append(cc.problem_params(chain.fixed, chain.lower, chain.upper, targets, jm, w_axis=self._w_axis(task)))
            # seeded by module names, so a robot gets the same restarts whichever catalogue it comes from
            rng = np.random.default_rng([self.seed, zlib.crc32(str(robot.arrangement).encode())])
            Q = np.zeros((jm, len(targets) * R))
            Q[:n] = rng.uniform(chain.lower[:, None], chain.upper[:, None], (n, len(targets) * R))
            Qs.append(Q)
            items.extend((k, i, R) for i in range(len(targets)))
        checkers = [_LazyChecker(robot, task) for robot, task in pairs]
        results: dict = {}
        complete, skipped = True, False
        if fail_fast is None:
            schedule = _chunks(items, CHUNK_COLUMNS)
        else:
            schedule = _growing([items[i] for i in _order(fail_fast, len(items))], CHUNK_COLUMNS)
        # with `retry_missing`, a whole evaluation's second round waits for every first round: it goes only to the
        # robots that missed few targets
        deferred = self.retry_missing is not None and fail_fast is None
        missed = Counter()  # targets each robot's first round missed so far
        for chunk in schedule:
            if _past(deadline):
                complete = False
                break
            complete = self._solve(chunk, pairs, checkers, Qs, Ps, jm, results, deadline, refusal) and complete
            missed.update(k for k, i, _ in chunk if (k, i) in results and not results[(k, i)].reached)
            if not deferred:
                complete = self._second_round(chunk, pairs, checkers, Ps, jm, results, deadline, refusal,
                                              missed) and complete
            if fail_fast is not None and not all(results[(k, i)].reached for k, i, _ in chunk):
                skipped = True
                break
        if deferred and complete:
            complete = self._second_round(items, pairs, checkers, Ps, jm, results, deadline, refusal, missed)
        datas, poses = {}, {}
        for k, i, R in items:
            robot, task = pairs[k]
            if (k, i) not in results and skipped:
                # not attempted: every such target is reported at one configuration, so a 10,000-target verdict
                # costs one FK here, not one per target
                if k not in poses:
                    q = Qs[k][:robot.n_joints, i * R]
                    poses[k] = (q, robot.fk(q, robot.model.createData()))
                q, pose = poses[k]
                ep, ea, er = task.targets[i].errors(pose)
                results[(k, i)] = TargetResult(False, q, ep, ea, 0.0, failure="skipped", orientation_error=er)
            elif (k, i) not in results:
                q = Qs[k][:robot.n_joints, i * R]
                data = datas.setdefault(k, robot.model.createData())
                ep, ea, er = task.targets[i].errors(robot.fk(q, data))
                results[(k, i)] = TargetResult(False, q, ep, ea, 0.0, failure="time", orientation_error=er)
            elif fail_fast is None or results[(k, i)].failure == "collision":
                # the depth only for the final answer (the checks in between need none); for a verdict only where a
                # collision is why the target failed
                results[(k, i)] = _with_depth(checkers[k], results[(k, i)])
            elif results[(k, i)].penetration is None:
                results[(k, i)] = replace(results[(k, i)], penetration=0.0)
        return [Evaluation(robot.arrangement, [results[(k, i)] for i in range(len(task.targets))],
                           task.cost(robot.arrangement), (self.name,), complete=complete)
                for k, (robot, task) in enumerate(pairs)]

    def _solve(self, batch, pairs, checkers, Qs, Ps, jm, results, deadline, refusal=None) -> bool:
        """Both stages for one chunk of items; False when the deadline cut them short."""
        Xq, Xp, items, width = [], [], [], 0
        for k, i, R in batch:
            Xq.append(Qs[k][:, i * R:(i + 1) * R])
            Xp.append(np.repeat(Ps[k][:, i:i + 1], R, axis=1))
            items.append((k, i, np.arange(width, width + R)))
            width += R
        X = np.vstack([np.hstack(Xq), np.full((1, width), cc.LAMBDA0), np.hstack(Xp)])

        def pick(item, Xs):
            k, i, _ = item
            robot, task = pairs[k]
            return self._pick(robot, checkers[k], task, task.targets[i], Xs[:robot.n_joints].T, refusal)

        # stage 1: pose only; items drop out once a restart reaches their target without collision
        open_items, done = list(items), 0
        while open_items and done < self.iterations:
            if done and _past(deadline):
                for it in open_items:
                    results[it[:2]] = replace(results[it[:2]], failure="time")
                return False
            chunk = min(self.check_every, self.iterations - done)
            cols = np.concatenate([it[2] for it in open_items])
            X[:, cols] = self._run(jm, 0, False, chunk, X[:, cols])
            done += chunk
            for it in open_items:
                results[it[:2]] = pick(it, X[:, it[2]])
            open_items = [it for it in open_items if not results[it[:2]].reached]

        # stage 2: collision-aware refinement of the closest pose solutions of targets whose solutions all collide
        retry = [it for it in open_items if results[it[:2]].failure == "collision" and pairs[it[0]][0].n_joints > 0]
        if retry and _past(deadline):
            for it in retry:
                results[it[:2]] = replace(results[it[:2]], failure="time")
            return False
        if retry:
            starts, P2_cols, near = [], [], []
            for k, i, cols in retry:
                robot, task = pairs[k]
                K = min(self.collision_restarts, len(cols))
                best = cols[self._closest(robot, task, task.targets[i], X[:robot.n_joints, cols], K)]
                starts.append(best)
                near.append(self._nearby_boxes(robot, task.obstacles, X[:robot.n_joints, best].T))
            nb = next(b for b in BOX_BUCKETS if b >= max(len(b_) for b_ in near))
            for (k, i, cols), best, boxes in zip(retry, starts, near):
                robot, task = pairs[k]
                chain = robot.chain
                P2 = cc.problem_params(chain.fixed, chain.lower, chain.upper,
                                       cc.target_rows(task.targets[i:i + 1], self._w_rot(task)), jm, boxes,
                                       nb, self._w_axis(task), np.full(robot.n_joints + 1, self.body_radius))
                P2_cols.append(np.repeat(P2, len(best), axis=1))
            X2 = np.vstack([X[:jm, np.concatenate(starts)], np.full((1, sum(map(len, starts))), cc.LAMBDA0),
                            np.hstack(P2_cols)])
            X2 = self._run(jm, nb, True, self.collision_iterations, X2)
            offset = 0
            for it, best in zip(retry, starts):
                again = pick(it, X2[:, offset:offset + len(best)])
                offset += len(best)
                if not again.reached:  # keep the shallower of the two answers
                    before, again = (_with_depth(checkers[it[0]], r) for r in (results[it[:2]], again))
                    again = again if again.penetration < before.penetration else before
                results[it[:2]] = again
        return True

    def _second_round(self, chunk, pairs, checkers, Ps, jm, results, deadline, refusal, missed) -> bool:
        """Fresh restarts (`retry_restarts` each, seeded by robot and target) for the targets of `chunk` the first
        round did not reach, of robots whose first round `missed` (so far) at most `retry_missing`; an answer they
        reach replaces the first round's, which otherwise stands. False when the deadline cut them short. A verdict
        agrees with the whole evaluation: once a robot's first round has missed more, none of its misses is retried,
        nor would be in the whole evaluation, and the robot fails either way."""
        again = [(k, i) for k, i, _ in chunk if not results[(k, i)].reached and results[(k, i)].failure != "time"]
        if self.retry_missing is not None:
            again = [(k, i) for k, i in again if missed[k] <= self.retry_missing]
        if not again or not self.retry_restarts:
            return True
        R = self.retry_restarts
        Qs, items = {}, []
        for k, i in again:
            robot, task = pairs[k]
            chain, n = robot.chain, robot.n_joints
            if k not in Qs:
                Qs[k] = np.zeros((jm, len(task.targets) * R))
            rng = np.random.default_rng([self.seed, zlib.crc32(str(robot.arrangement).encode()), 1, i])
            Qs[k][:n, i * R:(i + 1) * R] = rng.uniform(chain.lower[:, None], chain.upper[:, None], (n, R))
            items.append((k, i, R))
        second, complete = {}, True
        for part in _chunks(items, CHUNK_COLUMNS):
            if not self._solve(part, pairs, checkers, Qs, Ps, jm, second, deadline, refusal):
                complete = False
                break
        for key, r in second.items():
            if r.reached:
                results[key] = r
        return complete

    @staticmethod
    def _w_axis(task) -> float:
        return task.eps_p / np.sqrt(2 * task.eps_n)  # a tolerance-sized axis error weighs like eps_p

    @staticmethod
    def _w_rot(task) -> float:
        return task.eps_p / (2 * np.sin(task.eps_r / 2))  # so does a tolerance-sized rotation error (at least)

    @staticmethod
    def _run(jm, nb, collisions, iterations, X) -> np.ndarray:
        return cc.call(cc.batched_solver(jm, nb, collisions, iterations, X.shape[1]), X)[0]

    @staticmethod
    def _closest(robot, task, target, Q, k) -> np.ndarray:
        """Indices of the k restarts (columns of Q) with the smallest pose error."""
        data = robot.model.createData()
        err = [task.error_score(target.errors(robot.fk(q, data))) for q in Q.T]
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
        lo, hi = (np.array(v) for v in zip(*(b.aabb() for b in obstacles)))
        gap = np.linalg.norm(np.maximum(np.maximum(lo[None] - pts[:, None, :], pts[:, None, :] - hi[None]), 0), axis=2)
        nearest = gap.min(axis=0)
        order = np.argsort(nearest)
        return [obstacles[k] for k in order if nearest[k] < margin][:limit]

    @staticmethod
    def _pick(robot, checker, task, target, Qi, refusal=None) -> TargetResult:
        """Exact check of one target's restarts, best pose error first (the errors and the reach rule are the
        task's: `Target.errors`, `Task.within`). The pose checks (`refusal`) come before the collision check: they
        cost a fraction of it. A target fails by collision where a solution they accept collides, else by the
        refusing check's name where they refused one, else as unreachable."""
        data = robot.model.createData()
        scored = [(target.errors(robot.fk(q, data)), q) for q in Qi]
        scored.sort(key=lambda s: task.error_score(s[0]))
        winner, alternatives, best_colliding, refused = None, [], None, None
        for err, q in scored:
            if not task.within(err):
                break
            if winner is not None:
                alternatives.append(q)  # checked only if a later evaluator rejects the winner
                continue
            why = refusal(robot, task, q) if refusal is not None else ""
            if why:
                if refused is None:
                    refused = (err, q, why)
            elif checker.collides(q):
                if best_colliding is None:
                    best_colliding = (err, q)
            else:
                winner = (err, q)
        if winner is not None:
            (ep, ea, er), q = winner
            return TargetResult(True, q, ep, ea, 0.0, alternatives=alternatives, orientation_error=er)
        if best_colliding is not None:
            (ep, ea, er), q = best_colliding
            failure = "collision"
        elif refused is not None:
            (ep, ea, er), q, failure = refused
        else:
            (ep, ea, er), q = scored[0]
            failure = "unreachable"
        # penetration None: measured only if this stays the answer (evaluate_many), not at every check
        return TargetResult(False, q, ep, ea, None, failure=failure, orientation_error=er)


class _LazyChecker:
    """A robot's collision checker, built on the first query: most restarts of an unreachable target never need
    one, and building it (geometry model and data) costs as much as solving one target."""

    def __init__(self, robot, task):
        self.robot, self.task, self.checker = robot, task, None

    def _get(self):
        if self.checker is None:
            self.checker = self.robot.collision_checker_for(self.task)
        return self.checker

    def collides(self, q) -> bool:
        return self._get().collides(q)

    def penetration(self, q) -> float:
        return self._get().penetration(q)


def _with_depth(checker, r: TargetResult) -> TargetResult:
    """`r` with its penetration measured, where it is not yet."""
    return r if r.penetration is not None else replace(r, penetration=checker.penetration(r.joint_angles))


def _past(deadline) -> bool:
    return deadline is not None and time.perf_counter() >= deadline


def _order(first, n: int) -> list[int]:
    """The indices 0..n-1, those of `first` first in its order (repeats and others dropped), the rest after."""
    seen = list(dict.fromkeys(int(i) for i in first if 0 <= int(i) < n))
    rest = set(range(n)) - set(seen)
    return seen + sorted(rest)


def _growing(items, limit: int):
    """Consecutive groups of 1, 2, 4, ... items (at most `limit` restarts each, at least one item)."""
    start, size = 0, 1
    while start < len(items):
        group = items[start:start + size]
        yield from _chunks(group, limit)
        start, size = start + size, size * 2


def _chunks(items, limit: int):
    """Consecutive runs of items (k, i, R) of at most `limit` restarts in all (at least one item each)."""
    chunk, width = [], 0
    for it in items:
        if chunk and width + it[2] > limit:
            yield chunk
            chunk, width = [], 0
        chunk.append(it)
        width += it[2]
    if chunk:
        yield chunk


@hookimpl
def modsyn_evaluators():
    return [CasadiIK]
