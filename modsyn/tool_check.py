"""The tool check: a target that an end-effector cannot reach without touching an obstacle, whatever arm holds it.

A reached target pins the tool down to the task's tolerances: its tip within eps_p of the target position, and its
axis within acos(1 - eps_n) of the target axis with any spin about it (a full-pose target: its orientation within
eps_r of the target's). The end-effector's own shapes ride with the tip. If they overlap an obstacle at every such
pose, no robot ending in that end-effector reaches the target, and no search needs to evaluate one to learn it.

`blocking(tool, target, task)` proves that claim by subdividing the set of admissible tip poses. A cell is a box of
parameters around a centre pose T_c: tip offset u (|u| <= eps_p), tilt w (a rotation vector, |w| <= the angular
tolerance; 2 components perpendicular to the target axis, 3 for a full pose) and, for an axis target, spin s about
the tool axis. Between T_c and any pose of the cell, a point x of a tool shape (tip frame) moves by at most
    delta = |h_u| + (|h_w| + h_s) |x|          (h: the cell's half-widths)
because the exponential map of SO(3) is 1-Lipschitz (non-negative curvature) and a rotation by phi moves x by at most
phi |x|. For convex shapes the penetration depth moves by at most the Hausdorff distance (support functions do), so a
depth greater than delta at T_c proves every pose of the cell collides. A cell whose centre is admissible and
collision-free disproves the claim; anything else is split in two along its widest term. Only convex primitives take
part (boxes, spheres, cylinders, capsules; a mesh is left out, which can only weaken the check). Budgets bound the
work, in cells per target and in distance queries per target and per caller (`Allowance`: a task of many targets
among many obstacles stays cheap): running out means "not proven", never "blocked".

The module that holds the end-effector rides with it too. A link or bracket is rigid with it, so its shapes join the
tool's as they are. An actuator's body turns about its output z axis by the joint angle, which the tip pose does not
fix; what stays in place at every angle does (`_invariant`): a box, cylinder or capsule along that axis, e off it,
holds the coaxial cylinder (capsule) of its inscribed radius less e at every angle, and a sphere the sphere of its
radius less e. `blocking(tool, target, task, holder=h)` proves that no robot ending in h and the tool reaches the
target.

The proof holds relative to what the evaluators call a collision (coal, no security margin), as the Pruner's base
check does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .module import Shape
from .robot import coal_shape, coal_transform
from .rotations import rotation_about

CONVEX = ("box", "sphere", "cylinder", "capsule")
DEPTH_TOL = 1e-6   # coal's EPA returns depths to about this: a margin in favour of "not proven"
SLACK = 1e-9       # the tolerances are widened by this, so that rounding never proves a reachable target blocked
MAX_CELLS = 4000   # per (end-effector, target); the blocked targets of the benchmark's tasks take 19-103
MAX_QUERIES = 20_000  # coal distance queries per (end-effector, target): about 0.2 s
TOOL_QUERIES = 100_000  # per end-effector over a task's targets (`first_blocked`, the Pruner's): about 1 s
HELD_QUERIES = 30_000  # for every (holder, end-effector) pair of a catalogue together (the Pruner's): 0.3 s at most


class Allowance:
    """Distance queries the proofs of one caller may still spend, together."""

    def __init__(self, queries: int):
        self.left = int(queries)


@dataclass(frozen=True)
class Blocked:
    """A proof that end-effector `tool` (held by the module `holder`, if named) cannot reach target `target` (its
    index): the obstacles (indices into `task.obstacles`, with a description each) its shapes overlap at every
    admissible pose, and the cells it took."""
    tool: str
    target: int
    obstacles: tuple[int, ...]
    described: tuple[str, ...]
    cells: int
    holder: str | None = None

    def message(self) -> str:
        if self.holder is None:
            return (f"target {self.target}: the end-effector {self.tool!r} overlaps "
                    f"{'; '.join(self.described)} at every pose within the task's tolerances, so no robot ending in "
                    f"it reaches the target")
        return (f"target {self.target}: the end-effector {self.tool!r} on {self.holder!r} overlaps "
                f"{'; '.join(self.described)} at every pose within the task's tolerances (whatever the joint angle), "
                f"so no robot ending in the two reaches the target")


def _describe(k: int, o) -> str:
    centre = ", ".join(f"{x:.3f}" for x in o.center)
    return f"obstacle {k} ({o.kind} at [{centre}])"


class _Tool:
    """An end-effector's convex shapes in its tip frame, and those of the module holding it where one is given (an
    actuator's: their `_invariant` parts), each with its radius max |x| about the tip."""

    def __init__(self, tool, holder=None):
        self.name, self.holder = tool.name, None if holder is None else holder.name
        placed = [(s, s.origin.matrix) for s in tool.shapes if s.type in CONVEX]
        if holder is not None:
            to_output = np.linalg.inv(holder.transform.matrix)  # the holder's output frame is the tool's input
            for s in holder.shapes:
                if s.type in CONVEX:
                    P = to_output @ s.origin.matrix
                    part = (s, P) if holder.joint is None else _invariant(s, P)
                    if part is not None:
                        placed.append(part)
        to_tip = np.linalg.inv(tool.transform.matrix)
        self.items = []  # (coal shape, pose in the tip frame, radius about the tip)
        for s, P in placed:
            P = to_tip @ P
            self.items.append((coal_shape(s), P, float(np.linalg.norm(P[:3, 3]) + np.linalg.norm(s.half_extents))))
        self.radius = max((r for _, _, r in self.items), default=0.0)
        # spin about the tool axis changes nothing when every shape is a solid of revolution about it
        self.symmetric = all(_about_axis(shape, P) for shape, P, _ in self.items)


def _invariant(s: Shape, P: np.ndarray) -> tuple[Shape, np.ndarray] | None:
    """The part of shape `s` (pose P in an actuator's output frame) that is inside it at every angle of the joint
    (a rotation about that frame's z axis), as (shape, pose), or None. A shape e off the axis and tilted by delta from
    it loses e, and delta times its extent, from its radius (and that from its half-length)."""
    e = math.hypot(P[0, 3], P[1, 3])
    Q = np.eye(4)  # on the axis, at the shape's height
    Q[2, 3] = P[2, 3]
    if s.type == "sphere":
        return (Shape("sphere", (s.dims[0] - e,)), Q) if s.dims[0] > e else None
    # a rotation by delta about the shape's centre moves its points by at most delta times their distance to it
    tilt = math.acos(min(1.0, abs(P[2, 2]))) * float(np.linalg.norm(s.half_extents))
    inscribed = min(s.dims[0], s.dims[1]) / 2 if s.type == "box" else s.dims[0]
    radius, half = inscribed - e - tilt, (s.dims[2] if s.type == "box" else s.dims[1]) / 2 - tilt
    if radius <= 0 or half <= 0:
        return None
    return Shape("capsule" if s.type == "capsule" else "cylinder", (radius, 2 * half)), Q


def _about_axis(shape, P) -> bool:
    on_axis = abs(P[0, 3]) < 1e-12 and abs(P[1, 3]) < 1e-12
    if isinstance(shape, coal.Sphere):
        return on_axis
    if isinstance(shape, (coal.Cylinder, coal.Capsule)):
        return on_axis and abs(abs(P[2, 2]) - 1.0) < 1e-12
    return False


def blocking(tool, target, task, target_index: int = 0, max_cells: int = MAX_CELLS,
             allowance: Allowance | None = None, holder=None) -> Blocked | None:
    """A proof that `tool` (an end-effector Module; on the module `holder`, if given) overlaps an obstacle at every
    pose reaching `target` within the task's tolerances, or None when there is a collision-free such pose or no proof
    within `max_cells` cells and MAX_QUERIES queries (and what is left of `allowance`, which the queries spend)."""
    return _blocking(_Tool(tool, holder), target, task, target_index, max_cells, allowance or Allowance(MAX_QUERIES))


def first_blocked(tool, task, queries: int = TOOL_QUERIES, holder=None,
                  allowance: Allowance | None = None) -> Blocked | None:
    """The first target of `task` that `tool` (on `holder`, if given) is proven unable to reach, its proofs spending
    `queries` at most (or what is left of `allowance`, shared with other proofs)."""
    shapes, allowance = _Tool(tool, holder), allowance or Allowance(queries)
    return next((b for i, t in enumerate(task.targets)
                 if (b := _blocking(shapes, t, task, i, MAX_CELLS, allowance)) is not None), None)


def _blocking(shapes: _Tool, target, task, target_index, max_cells, allowance) -> Blocked | None:
    queries = min(MAX_QUERIES, allowance.left)
    if not shapes.items or not task.obstacles:
        return None
    eps_p = task.eps_p + SLACK
    p0 = np.asarray(target.position, dtype=float)
    obstacles = []
    for k, o in enumerate(task.obstacles):
        # a bounding-ball test first: most obstacles are nowhere near most targets
        if np.linalg.norm(o.center - p0) - np.linalg.norm(o.size) / 2 <= shapes.radius + eps_p:
            obstacles.append((k, o.coal(), coal_transform(o.placement)))
    if not obstacles:
        return None
    if target.full_pose:
        R0, n_tilt, tilt_tol, spin = np.asarray(target.orientation, float), 3, float(task.eps_r) + SLACK, False
        tilt_axes = np.eye(3)
    else:
        R0 = rotation_about(target.axis)
        tilt_tol = math.acos(max(-1.0, min(1.0, 1.0 - task.eps_n))) + SLACK
        n_tilt, spin, tilt_axes = 2, not shapes.symmetric, R0[:, :2]
    # parameters: u (3), w (n_tilt), s (1 if spin); a cell is (centre, half-widths)
    half = np.concatenate([np.full(3, eps_p), np.full(n_tilt, tilt_tol), [math.pi] if spin else []])
    scale = np.concatenate([np.ones(3), np.full(len(half) - 3, shapes.radius)])  # each width's reach in metres
    stack, cells, used = [(np.zeros(len(half)), half)], 0, set()
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    while stack:
        c, h = stack.pop()
        u, w = c[:3], c[3:3 + n_tilt]
        # cells wholly outside the admissible set hold no pose to prove anything about
        if _least_norm(u, h[:3]) > eps_p or _least_norm(w, h[3:3 + n_tilt]) > tilt_tol:
            continue
        cells += 1
        if cells > max_cells:
            return None
        R = pin.exp3(tilt_axes @ w) @ R0
        if spin:
            R = R @ _spin(c[-1])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p0 + u
        h_u, h_rot = float(np.linalg.norm(h[:3])), float(np.linalg.norm(h[3:3 + n_tilt])) + (h[-1] if spin else 0.0)
        proved, free = None, True
        for shape, P, radius in shapes.items:
            delta = h_u + h_rot * radius
            tf = coal_transform(T @ P)
            for k, obs, otf in obstacles:
                queries -= 1
                allowance.left -= 1
                if queries < 0:
                    return None
                result.clear()
                d = coal.distance(shape, tf, obs, otf, request, result)
                free = free and d > 0.0
                if -d > delta + DEPTH_TOL:
                    proved = k
                    break
            if proved is not None:
                break
        if proved is not None:
            used.add(proved)
            continue
        if free and np.linalg.norm(u) <= eps_p and np.linalg.norm(w) <= tilt_tol:
            return None  # an admissible pose where the tool touches nothing
        i = int(np.argmax(h * scale))
        for sign in (-1.0, 1.0):
            c2, h2 = c.copy(), h.copy()
            h2[i] = h[i] / 2
            c2[i] = c[i] + sign * h2[i]
            stack.append((c2, h2))
    return Blocked(shapes.name, target_index, tuple(sorted(used)),
                   tuple(_describe(k, task.obstacles[k]) for k in sorted(used)), cells, shapes.holder)


def _least_norm(c: np.ndarray, h: np.ndarray) -> float:
    """The least |x| over the box c +- h."""
    return float(np.linalg.norm(np.maximum(np.abs(c) - h, 0.0)))


def _spin(s: float) -> np.ndarray:
    cs, sn = math.cos(s), math.sin(s)
    return np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
