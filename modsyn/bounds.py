"""Bounds over the module tree: what the completions of a partial arrangement can add, and the necessary conditions
of feasibility that rule arrangements out before any IK.

`Completions(module_set)` is the one dynamic programming over the connection rule. A state is (last module, length):
the action mask (`moduleset.next_mask`, which `Arrangement.valid_next` calls) depends on nothing else, so the mask
of each state gives the rule, and every question about "the completions of a node" is a recursion over states:

- `count(last, length)`: how many complete arrangements extend the node (itself included when complete);
- `max_reach(last, length)`: the largest sum of module offsets a completion appends (-inf if none exists);
- `max_joints(last, length)` / `max_joints_of(module_set)`: most actuators a completion appends / any robot holds;
- `can_add_joints(last, length, k)`, `random_completion(rng, k)`: whether a completion appends exactly k actuators,
  and a random one that does (one walk; random robots for training);
- `frontier(last, length, w_joints, w_mass)`: the Pareto front of (offset appended, cost added) over completions,
  from which `least_cost(..., reach_needed)` reads the least cost a completion appending enough offset must add.
- `min_cost(last, length, w_joints, w_mass)`: the least cost any completion adds (the front's first entry).

`Pruner(task, module_set, evaluator_names, torque_margin)` holds the necessary checks (length, base, tool, torque) and
the lower bound on the cost of a node's cheapest completion that can pass them. A searcher that discards only nodes the
checks fail, or whose bound reaches the cost of a feasible robot already found, never loses an improvement, and the
least bound over its open nodes is a certified lower bound on the cheapest feasible cost (relative to the
evaluators' verdict: every arrangement cheaper than it has been evaluated infeasible or ruled out by a check).
"""
from __future__ import annotations

import bisect
import math
from functools import lru_cache

import coal
import numpy as np

from .arrangement import Arrangement
from .moduleset import next_mask
from .chain import Chain, within_torque_limits
from .robot import coal_shape, coal_transform
from .tool_check import HELD_QUERIES, Allowance, Blocked, first_blocked

GRAVITY = 9.81  # pinocchio's default, which the torque evaluator uses
CHECKS = ("length", "base", "tool", "torque")
# geometric slack in favour of keeping a robot, so that rounding never decides a check against a feasible one
SLACK = 1e-9
# the open segment's pose after a joint, shared: poses are only ever multiplied, never changed
_EYE4 = np.eye(4)
_EYE4.setflags(write=False)


class Completions:
    """Dynamic programming over the connection rule of one catalogue (see the module docstring). Use
    `Completions.of(module_set)`, which keeps one per catalogue."""

    def __init__(self, module_set):
        self.ms = ms = module_set
        self.offsets = np.array([float(np.linalg.norm(m.transform.matrix[:3, 3])) for m in ms.modules])
        # a breadth-first walk over states, one batched mask per length (the rule's home, `next_mask`), no
        # arrangements built: a fresh kit's states are many thousands, and training makes 16 kits a batch
        self._next: dict[tuple, np.ndarray] = {}
        layer, length = [None], 0
        while layer:
            b = len(layer)
            mask = next_mask(np.broadcast_to(ms.follows, (b, *ms.follows.shape)), ms.is_base[None],
                             np.broadcast_to(ms.is_end_effector, (b, len(ms))), ms.n_max,
                             [0 if last is None else last for last in layer], [length] * b)
            grown: dict[int, None] = {}  # the next layer in order of discovery
            for last, row in zip(layer, mask):
                self._next[(last, length)] = succ = np.flatnonzero(row)
                grown.update((int(j), None) for j in succ)
            layer, length = list(grown), length + 1
        self._count = lru_cache(maxsize=None)(self._count_uncached)
        self._reach = lru_cache(maxsize=None)(self._reach_uncached)
        self._joints = lru_cache(maxsize=None)(self._joints_uncached)
        self._exact = lru_cache(maxsize=None)(self._exact_uncached)
        self._frontiers: dict = {}
        self._extremes: dict = {}  # (min or max, w_joints, w_mass) -> state -> cost

    @classmethod
    def of(cls, module_set) -> "Completions":
        return _completions(module_set)

    def successors(self, last: int | None, length: int) -> np.ndarray:
        """Indices that may follow `last` at position `length` (the action mask, `moduleset.next_mask`)."""
        return self._next[(None if last is None else int(last), int(length))]

    def _done(self, last) -> bool:
        return last is not None and bool(self.ms.is_end_effector[last])

    def count(self, last: int | None, length: int) -> int:
        return self._count(None if last is None else int(last), int(length))

    def _count_uncached(self, last, length):
        if self._done(last):
            return 1
        return sum(self._count(int(j), length + 1) for j in self.successors(last, length))

    def max_reach(self, last: int | None, length: int) -> float:
        return self._reach(None if last is None else int(last), int(length))

    def _reach_uncached(self, last, length):
        if self._done(last):
            return 0.0
        return max((self.offsets[j] + self._reach(int(j), length + 1) for j in self.successors(last, length)),
                   default=-math.inf)

    def max_joints(self, last: int | None = None, length: int = 0) -> float:
        return self._joints(None if last is None else int(last), int(length))

    def _joints_uncached(self, last, length):
        if self._done(last):
            return 0
        return max((int(self.ms.is_actuator[j]) + self._joints(int(j), length + 1)
                    for j in self.successors(last, length)), default=-math.inf)

    def max_cost(self, w_joints: float, w_mass: float) -> float:
        """The cost of the most expensive complete arrangement (0 when there is none)."""
        return max(self._extreme(max, None, 0, w_joints, w_mass), 0.0)

    def states(self):
        """Every (last, length) some arrangement can be in ((None, 0): the empty one)."""
        return self._next.keys()

    def can_add_joints(self, last: int | None, length: int, joints: int) -> bool:
        """Whether some completion of the node appends exactly `joints` actuators (0 for a complete node)."""
        return self._exact(None if last is None else int(last), int(length), int(joints))

    def _exact_uncached(self, last, length, joints):
        if self._done(last):
            return joints == 0
        act = self.ms.is_actuator
        return any(joints - int(act[j]) >= 0 and self._exact(int(j), length + 1, joints - int(act[j]))
                   for j in self.successors(last, length))

    def random_completion(self, rng, joints: int, prefix: tuple = ()) -> tuple[int, ...]:
        """A complete arrangement (indices) extending `prefix` by exactly `joints` actuators, each module drawn
        uniformly among those that keep such a completion possible: one walk, never a rejected one. ValueError if
        there is none."""
        seq, left = list(prefix), int(joints)
        act = self.ms.is_actuator
        while not (seq and self._done(seq[-1])):
            last = seq[-1] if seq else None
            fits = [int(j) for j in self.successors(last, len(seq))
                    if left - int(act[j]) >= 0 and self.can_add_joints(int(j), len(seq) + 1, left - int(act[j]))]
            if not fits:
                raise ValueError(f"set {self.ms.name} has no complete arrangement with {joints} joints here")
            seq.append(fits[int(rng.integers(len(fits)))])
            left -= int(act[seq[-1]])
        return tuple(seq)

    def frontier(self, last: int | None, length: int, w_joints: float, w_mass: float):
        """The completions of the node as the Pareto front of (offset they append, cost they add): two ascending
        tuples, so the cheapest completion appending at least r of offset is the first entry with offset >= r.
        Empty when no completion exists. Needs non-negative weights (costs only grow along a path)."""
        table = self._frontiers.setdefault((float(w_joints), float(w_mass)), {})
        return self._frontier(table, None if last is None else int(last), int(length), w_joints, w_mass)

    def _frontier(self, table, last, length, wj, wm):
        key = (last, length)
        if key in table:
            return table[key]
        if self._done(last):
            table[key] = ((0.0,), (0.0,))
            return table[key]
        pairs = []
        for j in self.successors(last, length):
            j = int(j)
            step = self._step(j, wj, wm)
            offs, costs = self._frontier(table, j, length + 1, wj, wm)
            pairs.extend((o + self.offsets[j], c + step) for o, c in zip(offs, costs))
        pairs.sort(key=lambda p: (p[1], -p[0]))
        offs, costs = [], []
        for o, c in pairs:
            if not offs or o > offs[-1]:
                offs.append(o)
                costs.append(c)
        table[key] = (tuple(offs), tuple(costs))
        return table[key]

    def min_cost(self, last: int | None, length: int, w_joints: float, w_mass: float) -> float:
        """The least cost a completion of the node adds (0 for a complete node, inf when none exists): `least_cost`
        with no reach asked, without building the front (training asks it of every state of every fresh kit)."""
        return self._extreme(min, None if last is None else int(last), int(length), w_joints, w_mass)

    def _step(self, j: int, wj: float, wm: float) -> float:
        """The cost module j adds."""
        return wj * float(self.ms.is_actuator[j]) + wm * self.ms.modules[j].mass

    def _extreme(self, pick, last, length, wj, wm) -> float:
        """`pick` (min or max) of the cost the node's completions add, memoised per state: summed as the front sums
        (child's cost + step), and addition is monotone, so the least equals the front's first entry exactly."""
        table = self._extremes.setdefault((pick, float(wj), float(wm)), {})

        def fold(last, length):
            key = (last, length)
            if key not in table:
                table[key] = 0.0 if self._done(last) else pick(
                    (fold(int(j), length + 1) + self._step(int(j), wj, wm) for j in self.successors(last, length)),
                    default=math.inf if pick is min else -math.inf)
            return table[key]
        return fold(last, length)

    def least_cost(self, last: int | None, length: int, w_joints: float, w_mass: float, reach_needed: float):
        """A lower bound on the cost a completion must add to append at least `reach_needed` of offset (inf: none
        can)."""
        offs, costs = self.frontier(last, length, w_joints, w_mass)
        k = bisect.bisect_left(offs, reach_needed - SLACK)
        return costs[k] if k < len(offs) else math.inf


@lru_cache(maxsize=32)
def _completions(module_set) -> Completions:
    return Completions(module_set)


def remaining_reach(arrangement: Arrangement) -> float:
    """Largest sum of module offsets the completions of `arrangement` can append (0 when complete): by the triangle
    inequality it bounds the reach they add."""
    if not arrangement.indices:
        return math.inf
    return Completions.of(arrangement.module_set).max_reach(arrangement.indices[-1], len(arrangement))


def max_joints_of(module_set) -> int:
    """Most actuators a complete arrangement of the catalogue can hold within n_max (at least 1)."""
    return max(1, int(Completions.of(module_set).max_joints()))


class Pruner:
    """The necessary checks of one task, catalogue and evaluator stack.

    - length: every target must lie within the chain's reach bound (`Chain.reach`) plus the position tolerance; for
      a partial arrangement the bound adds the most offset any completion can append, so a failing node removes its
      whole subtree.
    - base: body 0 (the base and the first actuator's housing) does not move with the joints; if any of its shapes
      touches an obstacle, every configuration collides. Known once the first actuator is placed.
    - tool: the end-effector's own shapes, or they and those of the module holding it, overlap an obstacle at every
      tip pose that reaches some target (`modsyn.tool_check`); every robot ending in it (in the two) fails.
      `unreachable()` says when that holds for every end-effector of the catalogue, alone or on each module that can
      hold it: then no robot is feasible and no search need start.
    - torque (only with the `torque` evaluator in the stack): a lower bound on the static torque of the first joint,
      valid for every configuration that puts the tip within eps_p of a target (`torque_bound`). Complete
      arrangements only: appending modules can lower the bound, so a partial one's says nothing of its completions.

    `reason(arrangement)` names the first check an arrangement fails, or None; `expand(arrangement)` makes the same
    decisions for the children of a node that passed, walking the node's chain once.
    """

    def __init__(self, task, module_set, evaluator_names=(), torque_margin: float = 1.0):
        self.task = task
        self.ms = ms = module_set
        self.dp = Completions.of(ms)
        self.offsets = self.dp.offsets
        self.mats = [m.transform.matrix for m in ms.modules]
        # the chain is built on the base; the task's base pose puts it in the world
        self.base = np.eye(4) if task.base is None else np.asarray(task.base, dtype=float)
        self.targets = task.target_array[:, :3]
        self.far = float(np.max(np.linalg.norm(self.targets - self.base[:3, 3], axis=1)))
        self.use_torque = "torque" in tuple(evaluator_names)
        self.torque_margin = float(torque_margin)
        self.obstacles = []
        for o in task.obstacles:
            self.obstacles.append((o.coal(), coal_transform(o.placement)))
        self.shapes = [[(coal_shape(s), s.origin.matrix) for s in m.shapes] for m in ms.modules]
        # (closed segments' length, open segment's pose, no joint yet) of children not yet expanded: expanding one
        # then needs no chain of its own; dropped when it is expanded
        self._segments: dict[tuple, tuple] = {}
        self._axes: dict[tuple, tuple] = {}  # `_first_axis` by prefix
        self._blocked: dict[int, Blocked | None] = {}  # `tool_blocked` by end-effector index
        self._held: dict[tuple[int, int], Blocked | None] = {}  # `held_blocked` by (holder, end-effector)
        self._held_allowance = Allowance(HELD_QUERIES)
        # per module, |output - centre of mass| and |centre of mass| (`torque_bound`'s R_k and D_k terms)
        coms = [np.asarray(m.com, dtype=float) for m in ms.modules]
        self._com_offsets = [(float(np.linalg.norm(M[:3, 3] - c)), float(np.linalg.norm(c)))
                             for M, c in zip(self.mats, coms)]

    def completions(self, arrangement: Arrangement) -> int:
        """How many complete arrangements start with `arrangement` (itself included when complete)."""
        idx = arrangement.indices
        return self.dp.count(idx[-1] if idx else None, len(idx))

    def least_extra_cost(self, last, length, reach_needed: float) -> float:
        return self.dp.least_cost(last, length, self.task.w_joints, self.task.w_mass, reach_needed)

    # -- the checks, from the core's definitions -------------------------------------------------------------------
    def reach_bound(self, arrangement: Arrangement) -> float:
        """An upper bound on the reach of every completion. Appending a module adds at most its own offset to the
        open segment (triangle inequality; rotations keep lengths), and a new segment is at most the sum of its
        modules' offsets, so reach(completion) <= reach(prefix) + the largest appended offset sum."""
        if not arrangement.indices:
            return math.inf
        return Chain.of(arrangement).reach + remaining_reach(arrangement)

    def length_ok(self, arrangement: Arrangement) -> bool:
        # |p_tip| <= reach in every configuration, and a reached target has |p - p_tip| <= eps_p
        return self.reach_bound(arrangement) + self.task.eps_p + SLACK >= self.far

    def _shape_collides(self, shape, pose) -> bool:
        """Whether `shape` at `pose` (4x4, in the base frame) touches an obstacle."""
        tf = coal_transform(self.base @ pose)
        return any(coal.collide(shape, tf, box, btf, coal.CollisionRequest(), coal.CollisionResult())
                   for box, btf in self.obstacles)

    def body0_collides(self, arrangement: Arrangement) -> bool:
        """Whether a shape on body 0 (every module up to and including the first actuator) touches an obstacle."""
        if not self.obstacles:
            return False
        return any(ps.body == 0 and self._shape_collides(coal_shape(ps.shape), ps.pose)
                   for ps in Chain.of(arrangement).shapes)

    def tool_blocked(self, j: int) -> Blocked | None:
        """The first target end-effector j is proven unable to reach (module_set index j), or None."""
        if j not in self._blocked:
            self._blocked[j] = first_blocked(self.ms.modules[j], self.task)
        return self._blocked[j]

    def held_blocked(self, h: int, j: int) -> Blocked | None:
        """The first target end-effector j on module h is proven unable to reach, or None; proofs of all pairs share
        HELD_QUERIES distance queries. A base holds nothing here: its pose is the task's, not a free one."""
        if (h, j) not in self._held:
            holder = self.ms.modules[h]
            self._held[(h, j)] = None if holder.kind == "base" else first_blocked(
                self.ms.modules[j], self.task, holder=holder, allowance=self._held_allowance)
        return self._held[(h, j)]

    def end_blocked(self, indices: tuple) -> Blocked | None:
        """The tool check of a complete arrangement (module indices): its end-effector's proof, alone or on the
        module before it."""
        j = indices[-1]
        return self.tool_blocked(j) or (self.held_blocked(indices[-2], j) if len(indices) > 1 else None)

    def unreachable(self) -> list[Blocked] | None:
        """When no end-effector of the catalogue passes the tool check, alone or on any module that can hold it: the
        proofs (one per end-effector, or one per holder of it); else None."""
        proofs = []
        for j in np.flatnonzero(self.ms.is_end_effector):
            alone = self.tool_blocked(int(j))
            if alone is not None:
                proofs.append(alone)
                continue
            holders = np.flatnonzero(self.ms.follows[:, j])
            for h in holders:
                held = self.held_blocked(int(h), int(j))
                if held is None:
                    return None
                proofs.append(held)
            if not len(holders):
                return None
        return proofs or None

    def _first_axis(self, prefix: tuple) -> tuple[np.ndarray, np.ndarray, float]:
        """(origin o, w = z x a, |w|) of joint 1 for the arrangement prefix ending at its actuator: every complete
        robot a search checks shares one of a few such prefixes, so each is computed once."""
        if prefix not in self._axes:
            F0 = self.base @ Chain.of(Arrangement(self.ms, prefix)).fixed[0]
            w = np.cross([0.0, 0.0, 1.0], F0[:3, 2])
            self._axes[prefix] = (F0[:3, 3], w, float(np.linalg.norm(w)))
        return self._axes[prefix]

    def torque_bound(self, arrangement: Arrangement) -> np.ndarray:
        """For each target, a lower bound (Nm) on |tau_1|, the static torque of the first joint, over every
        configuration whose tip is within eps_p of the target (zeros when there is no joint or its axis is vertical).

        Joint 1's axis a and origin o are fixed in the world (the base pose times `Chain.fixed[0]`). The gravity
        torque about it is
        tau_1 = -g * sum_k m_k w.(c_k - o) with w = z x a (|w| = sine of the axis' tilt), over the masses distal to
        joint 1 (every module after the first actuator, and the payload at the tip). Each term is bounded below
        independently of the others:
          w.(c_k - o) >= w.(p - o) - |w| (eps_p + R_k),  R_k >= |c_k - tip|  (offsets from c_k along the chain),
          w.(c_k - o) >= -|w| D_k,                       D_k >= |c_k - o|    (offsets from o along the chain),
        where p is the target (|tip - p| <= eps_p when reached). Flipping w when w.(p - o) < 0 gives the same bound
        on -tau_1, so |tau_1| >= g * sum_k m_k * max(|w.(p - o)| - |w| (eps_p + R_k), -|w| D_k).

        Only joint 1 gets a bound: every later axis moves with the joints before it, and those can turn the arm so
        that its torque is zero. Nor is a bound "at full horizontal extension" used: that is the worst case, a
        sufficient condition, not a necessary one.
        """
        ms, idx = self.ms, arrangement.indices
        out = np.zeros(len(self.targets))
        first = next((k for k, i in enumerate(idx) if ms.is_actuator[i]), None)
        if first is None:
            return out
        origin, w, wn = self._first_axis(idx[:first + 1])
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
            com_to_output, com_norm = self._com_offsets[i]
            masses.append(m.mass)
            R.append(com_to_output + after[k])
            D.append(before[k] + com_norm)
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
        # relative slack: rounding in the bound must never decide against a robot exactly at its limit
        return within_torque_limits(self.torque_bound(arrangement), self.ms.modules[first].joint.peak_torque,
                                    self.torque_margin * (1 + 1e-9))

    def reason(self, arrangement: Arrangement) -> str | None:
        """The first check `arrangement` fails (length, base, tool, torque), or None."""
        if not self.length_ok(arrangement):
            return "length"
        if self.body0_collides(arrangement):
            return "base"
        if arrangement.complete and self.end_blocked(arrangement.indices) is not None:
            return "tool"
        if arrangement.complete and not self.torque_ok(arrangement):
            return "torque"
        return None

    # -- the searches' incremental form ----------------------------------------------------------------------------
    def expand(self, node: Arrangement):
        """For each child of a node that passed the checks: (child, its cost, a lower bound on the cost of its
        cheapest completion that passes the length check, the check it fails or None). Builds the node's chain once;
        each child's reach is then the node's closed segments plus its open segment extended by the child."""
        ms, task = self.ms, self.task
        idx = node.indices
        if idx in self._segments:
            closed, T_open, on_body0 = self._segments.pop(idx)
        elif idx:
            chain = Chain.of(node)
            closed = float(sum(np.linalg.norm(F[:3, 3]) for F in chain.fixed[:-1]))
            T_open, on_body0 = chain.fixed[-1], chain.n_joints == 0
        else:
            closed, T_open, on_body0 = 0.0, _EYE4, True
        length = len(idx)
        for j in self.dp.successors(idx[-1] if idx else None, length):
            j = int(j)
            child = node.append(j)
            cost = task.cost(child)
            T_child = T_open @ self.mats[j]
            # the same sum, in the same order, as Chain.of(child).reach
            t = T_child[:3, 3]
            end = math.sqrt(t.dot(t))  # np.linalg.norm(t) exactly (its sum of squares, rounded root), faster
            reach = closed + end
            extra = self.least_extra_cost(j, length + 1, self.far - task.eps_p - reach)
            if not math.isfinite(extra):
                yield child, cost, math.inf, "length"
                continue
            # while no joint precedes it, the open segment's pose is module j's input frame in the world
            if on_body0 and self.obstacles and any(self._shape_collides(shape, T_open @ origin)
                                                   for shape, origin in self.shapes[j]):
                yield child, cost, math.inf, "base"
                continue
            if ms.is_end_effector[j] and self.end_blocked(child.indices) is not None:
                yield child, cost, math.inf, "tool"
                continue
            if ms.is_end_effector[j] and self.use_torque and not self.torque_ok(child):
                yield child, cost, math.inf, "torque"
                continue
            if not ms.is_end_effector[j]:
                # the child's segments, for when it is expanded in turn (Chain.of's sums, in its order)
                self._segments[child.indices] = ((reach, _EYE4, False) if ms.is_actuator[j] else
                                                 (closed, T_child, on_body0))
            yield child, cost, cost + extra, None

    def root_bound(self) -> float:
        """The least bound over the root's children: no arrangement cheaper than it passes the length check (inf when
        no end-effector passes the tool check)."""
        if self.unreachable():
            return math.inf
        return min((b for _, _, b, _ in self.expand(Arrangement(self.ms))), default=math.inf)
