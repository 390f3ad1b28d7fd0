"""`exhaustive`: pruned exhaustive search after Althoff et al. (2019).

Complete arrangements are enumerated cheapest first by a uniform-cost search over the module tree: a heap of partial
arrangements keyed on their cost w_J N_J + w_M M. Module masses and the weights are non-negative, so a child never
costs less than its parent and complete robots leave the heap in order of cost; the first feasible one is therefore
optimal, and the search stops there unless told to go on.

By default (`order=bound`) a partial arrangement is keyed on a lower bound of the cost of its cheapest completion
that can pass the length check (its cost plus the least cost any valid completion adding enough reach must add).
Complete robots still leave the heap in exactly the order of cost (the key never exceeds the cost of any completion
that is not pruned), but the cheap short prefixes, which with n_max = 16 can always be extended to enough reach and
so are never pruned themselves, wait in the heap until robots of that cost are due instead of flooding it: on far
targets the plain key spends its whole budget expanding them. `order=cost` is the plain key.

Before any IK, three cheap checks discard arrangements that cannot be feasible. Each is a necessary condition of
feasibility under the evaluators of the stack, so no feasible robot is ever pruned:

- length: every target must lie within the chain's reach bound (the sum of the fixed offsets, `Chain.reach`) plus
  the position tolerance. For a partial arrangement the bound adds the most offset any valid completion can append,
  so a failing node removes its whole subtree.
- base: body 0 (the base and the first actuator's housing) does not move with the joints; if any of its shapes
  touches an obstacle, every configuration collides. Known as soon as the first actuator is placed, so it prunes
  subtrees too.
- torque (only with the `torque` evaluator in the stack): a lower bound on the static torque of the first joint,
  valid for every configuration that puts the tip within eps_p of a target (`Pruner.torque_bound`). Complete
  arrangements only: appending modules can lower the bound (more distal offset loosens every term), so a partial
  arrangement's bound says nothing about its completions.

`pruned[check]` counts the complete arrangements a check removed, a pruned subtree counting all its completions;
`pruned_nodes[check]` counts the search-tree nodes it cut.
"""
from __future__ import annotations

import bisect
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
ORDERS = ("bound", "cost")
# geometric slack in favour of keeping a robot, so that rounding never decides a check against a feasible one
SLACK = 1e-9


class Pruner:
    """The necessary checks of one task, catalogue and evaluator stack.

    `reason(arrangement)` names the first check an arrangement (partial or complete) fails, or None, computed from
    the core's definitions (`Chain.of`); for a partial one, failing means every completion fails. `expand(indices)`
    is what the search runs: the same decisions for the children of a node that passed, computed incrementally.
    """

    def __init__(self, task, module_set, evaluator_names=(), torque_margin: float = 1.0):
        self.task = task
        self.ms = ms = module_set
        self.mats = [m.transform.matrix for m in ms.modules]
        self.rot = [M[:3, :3].copy() for M in self.mats]
        self.trans = [M[:3, 3].copy() for M in self.mats]
        self.offsets = np.array([np.linalg.norm(t) for t in self.trans])
        self.step_cost = [task.w_joints * float(ms.is_actuator[i]) + task.w_mass * m.mass
                          for i, m in enumerate(ms.modules)]
        self.targets = task.target_array[:, :3]
        self.far = float(np.max(np.linalg.norm(self.targets, axis=1)))
        self.use_torque = "torque" in tuple(evaluator_names)
        self.torque_margin = float(torque_margin)
        self.obstacles = []
        for b in task.obstacles:
            tf = coal.Transform3s()
            tf.setTranslation(np.asarray(b.center, dtype=float))
            self.obstacles.append((coal.Box(*b.size), tf))
        self.shapes = [[(coal_shape(s), s.origin.matrix) for s in m.shapes] for m in ms.modules]
        self._count = lru_cache(maxsize=None)(self._count_uncached)
        self._frontier = lru_cache(maxsize=None)(self._frontier_uncached)

    # -- the subtree below a node, by dynamic programming over (last module, length) -------------------------------
    def next_modules(self, last: int | None, length: int) -> np.ndarray:
        """Indices valid after `last` at position `length`: the rule of `Arrangement.valid_next`, without building
        arrangements."""
        ms = self.ms
        if last is None:
            return np.flatnonzero(ms.is_base)
        if length >= ms.n_max or ms.is_end_effector[last]:
            return np.zeros(0, dtype=int)
        mask = ms.follows[last] & ~ms.is_base
        if length == ms.n_max - 1:
            mask = mask & ms.is_end_effector
        return np.flatnonzero(mask)

    def _count_uncached(self, last: int, length: int) -> int:
        if self.ms.is_end_effector[last]:
            return 1
        return sum(self._count(int(j), length + 1) for j in self.next_modules(last, length))

    def _frontier_uncached(self, last: int, length: int):
        """The completions of a node ending in `last` at `length` modules as the Pareto front of (module offsets
        they append, cost they add): two ascending lists, so the cheapest completion appending at least r of offset
        is the first entry with offset >= r. Empty when no completion exists."""
        if self.ms.is_end_effector[last]:
            return (0.0,), (0.0,)
        pairs = []
        for j in self.next_modules(last, length):
            j = int(j)
            offs, costs = self._frontier(j, length + 1)
            pairs.extend((o + self.offsets[j], c + self.step_cost[j]) for o, c in zip(offs, costs))
        pairs.sort(key=lambda p: (p[1], -p[0]))
        offs, costs = [], []
        for o, c in pairs:
            if not offs or o > offs[-1]:
                offs.append(o)
                costs.append(c)
        return tuple(offs), tuple(costs)

    def completions(self, arrangement: Arrangement) -> int:
        """How many complete arrangements start with `arrangement` (itself included when complete)."""
        idx = arrangement.indices
        if not idx:
            return sum(self._count(int(b), 1) for b in np.flatnonzero(self.ms.is_base))
        return self._count(idx[-1], len(idx))

    def max_extra_reach(self, last: int, length: int) -> float:
        offs = self._frontier(last, length)[0]
        return offs[-1] if offs else -math.inf

    def least_extra_cost(self, last: int, length: int, reach_needed: float) -> float:
        """A lower bound on the cost a completion must add to append at least `reach_needed` of offset."""
        offs, costs = self._frontier(last, length)
        k = bisect.bisect_left(offs, reach_needed - SLACK)
        return costs[k] if k < len(offs) else math.inf

    # -- the checks, from the core's definitions -------------------------------------------------------------------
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
        return Chain.of(arrangement).reach + self.max_extra_reach(idx[-1], len(idx))

    def length_ok(self, arrangement: Arrangement) -> bool:
        # |p_tip| <= reach in every configuration, and a reached target has |p - p_tip| <= eps_p
        return self.reach_bound(arrangement) + self.task.eps_p + SLACK >= self.far

    def _shape_collides(self, shape, pose) -> bool:
        tf = coal.Transform3s()
        tf.setRotation(np.array(pose[:3, :3]))
        tf.setTranslation(np.array(pose[:3, 3]))
        return any(coal.collide(shape, tf, box, btf, coal.CollisionRequest(), coal.CollisionResult())
                   for box, btf in self.obstacles)

    def body0_collides(self, arrangement: Arrangement) -> bool:
        """Whether a shape on body 0 (every module up to and including the first actuator) touches an obstacle.
        Body 0 is fixed to the world, so its shapes are where they are in every configuration."""
        if not self.obstacles:
            return False
        return any(ps.body == 0 and self._shape_collides(coal_shape(ps.shape), ps.pose)
                   for ps in Chain.of(arrangement).shapes)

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
            R.append(float(np.linalg.norm(self.trans[i] - com)) + after[k])
            D.append(before[k] + float(np.linalg.norm(com)))
        if self.task.payload > 0:
            masses.append(self.task.payload)
            R.append(0.0)
            D.append(float(offs.sum()) if len(offs) else 0.0)
        if not masses:
            return out
        masses, R, D = np.array(masses), np.array(R), np.array(D)
        lever = np.abs((self.targets - origin) @ w)
        terms = np.maximum(lever[:, None] - wn * (self.task.eps_p + SLACK + R[None, :]), -wn * D[None, :])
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
        # relative slack: rounding in the bound must never decide against a robot exactly at its limit
        return bool(np.all(self.torque_bound(arrangement) <= limit * (1 + 1e-9)))

    def reason(self, arrangement: Arrangement) -> str | None:
        """The first check `arrangement` fails (length, base, torque), or None."""
        if not self.length_ok(arrangement):
            return "length"
        if self.body0_collides(arrangement):
            return "base"
        if arrangement.complete and not self.torque_ok(arrangement):
            return "torque"
        return None

    # -- the search's incremental form -----------------------------------------------------------------------------
    def expand(self, indices: tuple[int, ...]):
        """For each child of a node that passed the checks: (child indices, its cost, a lower bound on the cost of
        its cheapest completion that passes the length check, the check it fails or None). Walks the node's chain
        once, then each child in O(1), and builds no arrangement except for the torque check of complete children.
        """
        ms, task = self.ms, self.task
        closed, R, t = 0.0, np.eye(3), np.zeros(3)  # closed segments' offsets; the open segment's pose
        n_joints, mass, on_body0 = 0, 0, True
        for i in indices:
            t = R @ self.trans[i] + t
            R = R @ self.rot[i]
            mass += ms.modules[i].mass
            if ms.is_actuator[i]:
                n_joints += 1
                on_body0 = False
                closed += float(np.linalg.norm(t))
                R, t = np.eye(3), np.zeros(3)
        length = len(indices)
        last = indices[-1] if indices else None
        for j in self.next_modules(last, length):
            j = int(j)
            child = indices + (j,)
            # same sums, same order as Arrangement.cost: the complete robots' keys are their exact costs
            cost = task.w_joints * (n_joints + int(ms.is_actuator[j])) + task.w_mass * (mass + ms.modules[j].mass)
            reach = closed + float(np.linalg.norm(R @ self.trans[j] + t))
            needed = self.far - task.eps_p - reach
            extra = self.least_extra_cost(j, length + 1, needed)
            if not math.isfinite(extra):
                yield child, cost, math.inf, "length"
                continue
            if on_body0 and self.obstacles:
                # the open segment's pose is module j's input frame in the world while no joint precedes it
                T_in = np.eye(4)
                T_in[:3, :3], T_in[:3, 3] = R, t
                if any(self._shape_collides(shape, T_in @ origin) for shape, origin in self.shapes[j]):
                    yield child, cost, math.inf, "base"
                    continue
            if ms.is_end_effector[j] and self.use_torque and not self.torque_ok(Arrangement(ms, child)):
                yield child, cost, math.inf, "torque"
                continue
            yield child, cost, cost + extra, None


class Exhaustive:
    name = "exhaustive"
    description = ("pruned exhaustive search (Althoff et al. 2019): complete robots cheapest first, length, base "
                   "and static-torque checks before any IK")
    options = {
        "stop_at_first": (True, "stop at the first feasible robot, which is optimal in this order; false: go on "
                                "through every arrangement until the budget"),
        "order": ("bound", "heap key of a partial arrangement: bound (its cost plus the least cost a completion "
                           "with enough reach adds) | cost (its own cost); complete robots come in cost order "
                           "either way"),
    }

    def __init__(self, registry=None, stop_at_first=True, order="bound"):
        if isinstance(stop_at_first, str):
            stop_at_first = stop_at_first.strip().lower() not in ("0", "false", "no", "off")
        self.stop_at_first = bool(stop_at_first)
        if order not in ORDERS:
            raise ValueError(f"exhaustive: order must be one of {', '.join(ORDERS)}, got {order!r}")
        self.order = order
        self.pruned = {c: 0 for c in CHECKS}
        self.pruned_nodes = {c: 0 for c in CHECKS}

    def run(self, ctx):
        ms, task = ctx.module_set, ctx.task
        if task.w_joints < 0 or task.w_mass < 0:
            raise ValueError("exhaustive: cost order needs non-negative weights")
        torque_margin = getattr(ctx.evaluator.get("torque"), "margin", 1.0)
        pruner = Pruner(task, ms, ctx.evaluator.names, torque_margin)
        self.pruner = pruner
        self.pruned = {c: 0 for c in CHECKS}
        self.pruned_nodes = {c: 0 for c in CHECKS}
        if getattr(ctx, "stats", None) is None:
            ctx.stats = {}
        ctx.stats["pruned"] = self.pruned  # the same dicts, so the counts stay current while the search runs
        ctx.stats["pruned_nodes"] = self.pruned_nodes

        # entries (key, length, indices): ties go to the shorter, then the lexicographically smaller arrangement,
        # so the order is the same on every run
        heap = [(0.0, 0, ())]
        while heap:
            _, _, idx = heapq.heappop(heap)
            if idx and ms.is_end_effector[idx[-1]]:
                ev = ctx.evaluate(Arrangement(ms, idx))
                yield ev
                if ev.feasible and self.stop_at_first:
                    return
                continue
            for child, cost, bound, why in pruner.expand(idx):
                if why is not None:
                    self.pruned[why] += pruner._count(child[-1], len(child))
                    self.pruned_nodes[why] += 1
                    continue
                # a hair below the bound: its sums run in another order than the completions' own costs
                key = bound - 1e-12 if self.order == "bound" and len(child) and not ms.is_end_effector[child[-1]] \
                    else cost
                heapq.heappush(heap, (key, len(child), child))
            # expanding asks the budget too, so a long stretch of pruning without evaluations still stops on time
            yield None


@hookimpl
def modsyn_searchers():
    return [Exhaustive]
