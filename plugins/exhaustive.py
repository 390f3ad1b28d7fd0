"""`exhaustive`: pruned exhaustive search after Althoff et al. (2019).

Complete arrangements are enumerated cheapest first by a uniform-cost search over the module tree (a heap keyed on
the partial arrangement's cost w_J N_J + w_M M; module masses and the weights are non-negative, so a child never costs
less than its parent and complete robots leave the heap in order of cost). Because of that order the first feasible
robot is optimal, and the search stops there unless told to go on.

Before any IK, three cheap checks discard arrangements that cannot be feasible. Each is a necessary condition of
feasibility under the evaluators of the stack, so no feasible robot is ever pruned:

- length: every target must lie within the chain's reach bound (the sum of the fixed offsets, `Chain.reach`) plus
  the position tolerance. For a partial arrangement the bound adds the most offset any valid completion can append,
  so a failing node removes its whole subtree.
- base: body 0 (the base and the first actuator's housing) does not move with the joints; if any of its shapes
  touches an obstacle, every configuration collides. Known as soon as the first actuator is placed, so it prunes
  subtrees too.
- torque (only with the `torque` evaluator in the stack): a lower bound on the static torque of the first joint,
  valid for every configuration that puts the tip within eps_p of a target. See `Pruner.torque_bound`.
"""
from __future__ import annotations

import heapq
import math
from functools import lru_cache

import coal
import numpy as np

from modsyn.arrangement import Arrangement
from modsyn.chain import Chain
from modsyn.hookspecs import hookimpl
from modsyn.robot import coal_shape

GRAVITY = 9.81  # pinocchio's default, which the torque evaluator uses
CHECKS = ("length", "base", "torque")


class Pruner:
    """The necessary checks of one task, catalogue and evaluator stack. `reason(arrangement)` names the first check
    an arrangement (partial or complete) fails, or None; for a partial one, failing means every completion fails."""

    def __init__(self, task, module_set, evaluator_names=(), torque_margin: float = 1.0):
        self.task = task
        self.ms = ms = module_set
        self.mats = [m.transform.matrix for m in ms.modules]
        self.offsets = np.array([np.linalg.norm(M[:3, 3]) for M in self.mats])
        self.targets = task.target_array[:, :3]
        self.far = float(np.max(np.linalg.norm(self.targets, axis=1)))
        self.use_torque = "torque" in tuple(evaluator_names)
        self.torque_margin = float(torque_margin)
        self.obstacles = []
        for b in task.obstacles:
            tf = coal.Transform3s()
            tf.setTranslation(np.asarray(b.center, dtype=float))
            self.obstacles.append((coal.Box(*b.size), tf))
        self._count = lru_cache(maxsize=None)(self._count_uncached)
        self._extra = lru_cache(maxsize=None)(self._extra_uncached)

    # -- the subtree below a node, by dynamic programming over (last module, length) -------------------------------
    def _next(self, last: int, length: int) -> np.ndarray:
        """Indices valid after `last` at position `length`: the rule of `Arrangement.valid_next`, without building
        arrangements."""
        ms = self.ms
        if length >= ms.n_max or ms.is_end_effector[last]:
            return np.zeros(0, dtype=int)
        mask = ms.follows[last] & ~ms.is_base
        if length == ms.n_max - 1:
            mask = mask & ms.is_end_effector
        return np.flatnonzero(mask)

    def _count_uncached(self, last: int, length: int) -> int:
        if self.ms.is_end_effector[last]:
            return 1
        return sum(self._count(int(j), length + 1) for j in self._next(last, length))

    def _extra_uncached(self, last: int, length: int) -> float:
        """The largest sum of module offsets a valid completion can append (-inf when none completes)."""
        if self.ms.is_end_effector[last]:
            return 0.0
        return max((self.offsets[j] + self._extra(int(j), length + 1) for j in self._next(last, length)),
                   default=-math.inf)

    def completions(self, arrangement: Arrangement) -> int:
        """How many complete arrangements start with `arrangement` (itself included when complete)."""
        idx = arrangement.indices
        if not idx:
            return sum(self._count(int(b), 1) for b in np.flatnonzero(self.ms.is_base))
        return self._count(idx[-1], len(idx))

    # -- the checks ------------------------------------------------------------------------------------------------
    def reach(self, indices) -> float:
        """`Chain.of(arrangement).reach` from cached module matrices: each joint closes a segment whose offset is
        the norm of the product of the fixed transforms since the previous joint."""
        closed, T = 0.0, np.eye(4)
        for i in indices:
            T = T @ self.mats[i]
            if self.ms.is_actuator[i]:
                closed += float(np.linalg.norm(T[:3, 3]))
                T = np.eye(4)
        return closed + float(np.linalg.norm(T[:3, 3]))

    def reach_bound(self, arrangement: Arrangement) -> float:
        """An upper bound on the reach of every completion. Appending a module adds at most its own offset to the
        open segment (triangle inequality; rotations keep lengths), and a new segment is at most the sum of its
        modules' offsets, so reach(completion) <= reach(prefix) + the largest appended offset sum."""
        idx = arrangement.indices
        if not idx:
            return math.inf
        return self.reach(idx) + self._extra(idx[-1], len(idx))

    def length_ok(self, arrangement: Arrangement) -> bool:
        # |p_tip| <= reach for every configuration, and a reached target has |p - p_tip| <= eps_p
        return self.reach_bound(arrangement) + self.task.eps_p >= self.far

    def body0_collides(self, arrangement: Arrangement, only_last: bool = True) -> bool:
        """Whether a body-0 shape of the arrangement (every shape up to and including the first actuator) touches
        an obstacle. Body 0 is fixed to the world, so its shape poses are the same in every configuration; with
        `only_last`, only the last module's shapes are checked (its parent's were checked when it was made)."""
        if not self.obstacles or not arrangement.indices:
            return False
        ms, idx = self.ms, arrangement.indices
        first_joint = next((k for k, i in enumerate(idx) if ms.is_actuator[i]), None)
        last = len(idx) - 1
        if first_joint is not None and first_joint < last and only_last:
            return False  # the last module is on a moving body
        chain = Chain.of(arrangement)
        for ps in chain.shapes:
            if ps.body != 0 or (only_last and ps.module != last):
                continue
            shape = coal_shape(ps.shape)
            tf = coal.Transform3s()
            tf.setRotation(np.array(ps.pose[:3, :3]))
            tf.setTranslation(np.array(ps.pose[:3, 3]))
            for box, btf in self.obstacles:
                if coal.collide(shape, tf, box, btf, coal.CollisionRequest(), coal.CollisionResult()):
                    return True
        return False

    def torque_bound(self, arrangement: Arrangement) -> np.ndarray:
        """For each target, a lower bound (Nm) on |tau_1|, the static torque of the first joint, over every
        configuration whose tip is within eps_p of the target (zeros when there is no joint or its axis is vertical).

        Joint 1's axis a and origin o are fixed in the world. The gravity torque about it is
        tau_1 = -g * sum_k m_k w.(c_k - o) with w = z x a (|w| = sine of the axis' tilt), over the masses distal to
        joint 1 (every module after the first actuator, and the payload at the tip). Each term is bounded below
        independently of the others:
          w.(c_k - o) >= w.(p - o) - |w| (eps_p + R_k),  R_k >= |c_k - tip|  (offsets from c_k along the chain),
          w.(c_k - o) >= -|w| D_k,                       D_k >= |c_k - o|    (offsets from o along the chain),
        where p is the target (|tip - p| <= eps_p when reached). Flipping w when w.(p - o) < 0 gives the same bound
        on -tau_1, so |tau_1| >= g * sum_k m_k * max(|w.(p - o)| - |w| (eps_p + R_k), -|w| D_k).

        Only joint 1 gets a bound: every later axis moves with the joints before it, and those can turn the arm so
        that its torque is zero (e.g. a vertical first joint can yaw any horizontal second axis). Nor is a bound
        "at full horizontal extension" used: that is the worst case, a sufficient condition, not a necessary one.
        """
        ms, idx = self.ms, arrangement.indices
        out = np.zeros(len(self.targets))
        first = next((k for k, i in enumerate(idx) if ms.is_actuator[i]), None)
        if first is None:
            return out
        T = np.eye(4)
        for i in idx[:first + 1]:
            T = T @ self.mats[i]
        axis, origin = T[:3, 2], T[:3, 3]
        w = np.cross([0.0, 0.0, 1.0], axis)
        wn = float(np.linalg.norm(w))
        if wn < 1e-12:
            return out
        distal = idx[first + 1:]
        offs = np.array([self.offsets[i] for i in distal])
        after = np.concatenate([np.cumsum(offs[::-1])[::-1][1:], [0.0]]) if len(offs) else offs
        before = np.concatenate([[0.0], np.cumsum(offs)[:-1]]) if len(offs) else offs
        masses, R, D = [], [], []
        for k, i in enumerate(distal):
            m = ms.modules[i]
            if m.mass <= 0:
                continue
            com = np.asarray(m.com, dtype=float)
            masses.append(m.mass)
            R.append(float(np.linalg.norm(self.mats[i][:3, 3] - com)) + after[k])
            D.append(before[k] + float(np.linalg.norm(com)))
        if self.task.payload > 0:
            masses.append(self.task.payload)
            R.append(0.0)
            D.append(float(offs.sum()) if len(offs) else 0.0)
        if not masses:
            return out
        masses, R, D = np.array(masses), np.array(R), np.array(D)
        lever = np.abs((self.targets - origin) @ w)  # per target
        terms = np.maximum(lever[:, None] - wn * (self.task.eps_p + R[None, :]), -wn * D[None, :])
        return GRAVITY * (terms * masses[None, :]).sum(axis=1)

    def torque_ok(self, arrangement: Arrangement) -> bool:
        if not self.use_torque:
            return True
        first = next((i for i in arrangement.indices if self.ms.is_actuator[i]), None)
        if first is None:
            return True
        limit = self.ms.modules[first].joint.peak_torque * self.torque_margin
        if not math.isfinite(limit):
            return True
        # a relative slack keeps rounding in the bound from ever deciding against a robot exactly at its limit
        return bool(np.all(self.torque_bound(arrangement) <= limit * (1 + 1e-9)))

    def reason(self, arrangement: Arrangement, incremental: bool = False) -> str | None:
        """The first check `arrangement` fails (length, base, torque), or None. With `incremental`, the base check
        looks only at the last module, as the search does when its parent has passed."""
        if not self.length_ok(arrangement):
            return "length"
        if self.body0_collides(arrangement, only_last=incremental):
            return "base"
        if arrangement.complete and not self.torque_ok(arrangement):
            return "torque"
        return None


class Exhaustive:
    name = "exhaustive"
    description = ("pruned exhaustive search (Althoff et al. 2019): complete robots cheapest first, length, base "
                   "and static-torque checks before any IK")
    options = {
        "stop_at_first": (True, "stop at the first feasible robot, which is optimal in this order; false: go on "
                                "through every arrangement until the budget"),
    }

    def __init__(self, registry=None, stop_at_first=True):
        if isinstance(stop_at_first, str):
            stop_at_first = stop_at_first.strip().lower() not in ("0", "false", "no", "off")
        self.stop_at_first = bool(stop_at_first)
        self.pruned = {c: 0 for c in CHECKS}
        self.pruned_nodes = {c: 0 for c in CHECKS}

    @staticmethod
    def _torque_margin(evaluator) -> float:
        for ev in getattr(evaluator, "evaluators", ()):
            if ev.name == "torque":
                return float(getattr(ev, "margin", 1.0))
        return 1.0

    def run(self, ctx):
        ms, task = ctx.module_set, ctx.task
        names = tuple(getattr(ctx.evaluator, "names", ()))
        pruner = Pruner(task, ms, names, self._torque_margin(ctx.evaluator))
        self.pruner = pruner
        self.pruned = {c: 0 for c in CHECKS}
        self.pruned_nodes = {c: 0 for c in CHECKS}
        if getattr(ctx, "stats", None) is None:
            ctx.stats = {}
        ctx.stats["pruned"] = self.pruned  # the same dicts, so the counts stay current while the search runs
        ctx.stats["pruned_nodes"] = self.pruned_nodes

        # entries (cost, length, indices): ties in cost go to the shorter, then the lexicographically smaller
        # arrangement, so the order is the same on every run
        heap = [(0.0, 0, ())]
        while heap:
            _, _, idx = heapq.heappop(heap)
            node = Arrangement(ms, idx)
            if node.complete:
                ev = ctx.evaluate(node)
                yield ev
                if ev.feasible and self.stop_at_first:
                    return
                continue
            for child in node.children():
                why = pruner.reason(child, incremental=True)
                if why is not None:
                    self.pruned[why] += pruner.completions(child)
                    self.pruned_nodes[why] += 1
                    continue
                heapq.heappush(heap, (task.cost(child), len(child), child.indices))
            # a node whose children were all pruned asks the budget too, so a long run of cheap pruning still
            # stops on time
            yield None


@hookimpl
def modsyn_searchers():
    return [Exhaustive]
