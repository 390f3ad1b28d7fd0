"""Workcells: seeded families of realistic scenes whose targets some arm of the catalogue provably reaches.

Families (parameters in docs/workcells.md; any may be fixed by keyword, the others are drawn):

- `shelf`: 2-4 boards at random heights between two side walls, with a back, turned by a random yaw about the
  vertical and open towards the robot; targets between the boards, tool axis pointing into the shelf.
- `table`: a thin table top on four legs with objects on it; top-down grasps just above the objects.
- `bins`: open boxes of thin walls on a stand; targets inside the bins, tool axis pointing down into them.
- `wall`: a thin wall with targets in front of it and behind it below its top (reach over), or a floor-to-ceiling
  cylindrical pillar with targets on both sides of it (reach around).
- `random-boxes`: boxes of random sizes, aspect ratios and orientations, some thin, with some spheres and cylinders,
  each placed near a target.

All but `random-boxes` stand on a floor below the base.

Construction (why no set is infeasible): a *witness* arm is drawn first, a random complete arrangement of the
catalogue with 4-6 joints, and its tip poses at random joint angles (core FK, `Robot.fk`) form a cloud. The scene is
placed around a pose of that cloud, then targets are picked among the cloud poses that suit the family (in a shelf
bay pointing in, above the table pointing down, ...); where the cloud is thin, poses accepted so far are perturbed
(their joint angles moved slightly) and the new FK poses re-checked like any other. A pose becomes a target only if,
at its joint angles, the witness is free of self-collision and of every obstacle grown by `CLEARANCE` (core collision
checker), its tip lies outside every grown obstacle, and, where the catalogue declares torque checks
(`"torque" in module_set.checks`), every static joint torque is within its limit. Obstacles added after the targets
(objects, random boxes) must pass the same test against every target chosen. A target is the exact FK pose, so the
witness reaches it with zero error; the witness arrangement and its joint angles per target come with the task
(`Workcell.witness`) and are written beside each task file (`witnesses/set-000.json`), for anyone to re-check.

The robot's surroundings stay free: no obstacle comes within `base_keepout(module_set)` of the base (the farthest
point of any base and the module mounted on it, plus 6 cm), so no arm is rejected for its first body. Scenes are
anchored within about 0.65 m of the base and the floor spans the grid's footprint, so that the obstacles lie mostly
in the protocol's grid, [-0.625, 0.625]^3 (docs/workcells.md gives the measured fractions).
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .arrangement import Arrangement, random_arrangement
from .chain import Chain
from .files import load_data_file, save_data_file
from .obstacles import Cylinder, Sphere
from .robot import Robot
from .rotations import rotation_about
from .task import Box, Target, Task

CLEARANCE = 0.01       # m: the witness arm and every target keep this far from every obstacle
MIN_SEPARATION = 0.06  # m between two targets of a set
CLOUD = 20000          # random configurations per witness arm
WITNESS_JOINTS = (4, 6)
WITNESS_REACH = (0.7, 1.6)  # m, the chain's length bound: long enough for the scenes, short enough to stay in them
ARMS, SCENES_PER_ARM = 40, 8
SEEDS, PERTURB, PERTURB_RAD, ROUNDS, TESTS = 20, 60, 0.08, 4, 400  # growing the cloud near wanted poses (_Arm.pick)
Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Witness:
    """An arrangement and one joint solution per target: the proof that a task is feasible."""

    arrangement: Arrangement
    joint_angles: tuple[tuple[float, ...], ...]

    def to_dict(self) -> dict:
        return {"module_set": self.arrangement.module_set.name, "arrangement": str(self.arrangement),
                "joint_angles": [list(q) for q in self.joint_angles]}

    @classmethod
    def from_dict(cls, d: dict, module_set) -> "Witness":
        return cls(Arrangement.parse(module_set, d["arrangement"]),
                   tuple(tuple(float(x) for x in q) for q in d["joint_angles"]))


@dataclass(frozen=True)
class Workcell:
    task: Task
    witness: Witness
    family: str
    scene: dict = field(default_factory=dict)  # the scene parameters as drawn (or given)

    def witness_dict(self) -> dict:
        return {"family": self.family, "task": self.task.name, **self.witness.to_dict(), "scene": self.scene}


def witness_path(task_path: str | Path) -> Path:
    """Where the witness of a task file is: in a subfolder, so that the folder's own files are all task files."""
    p = Path(task_path)
    return p.parent / "witnesses" / p.name


def load_witness(task_path: str | Path, module_set) -> Witness:
    return Witness.from_dict(load_data_file(witness_path(task_path)), module_set)


def torque_checked(module_set) -> bool:
    return "torque" in getattr(module_set, "checks", ())


def base_keepout(module_set) -> float:
    """Radius about the base that obstacles stay out of: every base with every module that may be mounted on it."""
    ms, r = module_set, 0.0
    for b in np.flatnonzero(ms.is_base):
        for s in np.flatnonzero(ms.follows[b]):
            for ps in Chain.of(Arrangement(ms, (int(b), int(s)))).shapes:
                d = ps.shape.dims  # the radius of a sphere about the shape's centre that holds it
                half = {"box": np.asarray(d[:3]) / 2, "sphere": np.full(3, d[0])}.get(
                    ps.shape.type, np.array([d[0], d[0], d[1] / 2 + (d[0] if ps.shape.type == "capsule" else 0)]))
                r = max(r, float(np.linalg.norm(ps.pose[:3, 3]) + np.linalg.norm(half)))
    return r + CLEARANCE + 0.05


def _grown(o, r: float):
    """The obstacle grown by r on every side (a superset of all points within r of it)."""
    if o.kind == "sphere":
        return Sphere(o.center, o.radius + r)
    if o.kind == "cylinder":
        return Cylinder(o.center, o.radius + r, o.length + 2 * r, o.axis)
    return Box(o.center, o.size + 2 * r, o.orientation)


def _outside(points, obstacles, r: float = CLEARANCE) -> np.ndarray:
    """Which points lie farther than r from every obstacle."""
    points = np.atleast_2d(points)
    ok = np.ones(len(points), dtype=bool)
    for o in obstacles:
        ok &= ~np.atleast_1d(_grown(o, r).contains(points))
    return ok


def _near_base(obstacles, keepout: float) -> bool:
    return not _outside(np.zeros(3), obstacles, keepout)[0]


class _Arm:
    """The witness candidate: its robot and the tip poses of a cloud of random joint angles, grown where needed."""

    def __init__(self, arrangement: Arrangement, rng, samples: int, torque: bool):
        self.arrangement, self.robot, self.torque = arrangement, Robot(arrangement), torque
        self._data = self.robot.model.createData()
        self._self_checker = self.robot.collision_checker(())
        self._sound: dict[int, bool] = {}
        c = self.robot.chain
        self.q, self.p, self.n = np.empty((0, c.n_joints)), np.empty((0, 3)), np.empty((0, 3))
        self.extend(rng.uniform(c.lower, c.upper, (samples, c.n_joints)))

    def extend(self, q) -> None:
        T = np.array([self.robot.fk(qi, self._data) for qi in q]).reshape(-1, 4, 4)
        self.q = np.vstack([self.q, q])
        self.p, self.n = np.vstack([self.p, T[:, :3, 3]]), np.vstack([self.n, T[:, :3, 2]])

    def sound(self, i: int) -> bool:
        """Free of self-collision and within torque limits (cached: it does not depend on the scene)."""
        if i not in self._sound:
            ok = not self._self_checker.collides(self.q[i])
            if ok and self.torque:
                ok = bool(np.all(np.abs(self.robot.gravity_torques(self.q[i])) <= self.robot.chain.peak_torque))
            self._sound[i] = ok
        return self._sound[i]

    def checker(self, obstacles):
        return self.robot.collision_checker([_grown(o, CLEARANCE) for o in obstacles]) if obstacles \
            else self._self_checker

    def clear_of(self, i: int, obstacles, checker=None) -> bool:
        """Configuration i and its tip keep `CLEARANCE` from every obstacle."""
        return bool(_outside(self.p[i], obstacles)[0]) and not (checker or self.checker(obstacles)).collides(self.q[i])

    def pick(self, rng, want: Callable, obstacles, n: int, chosen=()) -> list[int]:
        """Up to `n` more poses where `want(p, n)` holds, sound, clear of `obstacles`, apart from `chosen` and each
        other. The random cloud is thin in a small region (a bin, a shelf bay), so each round that falls short grows
        it there: the poses accepted so far (at first, the ones wanted) seed `PERTURB` configurations each, joint
        angles moved by about `PERTURB_RAD`, whose FK poses are checked like any other."""
        checker, chosen, out, start = self.checker(obstacles), list(chosen), [], 0
        for round_ in range(ROUNDS):
            idx = start + np.flatnonzero(want(self.p[start:], self.n[start:]) & _outside(self.p[start:], obstacles))
            rng.shuffle(idx)
            for i in idx[:TESTS]:
                if len(out) >= n:
                    return out
                if all(np.linalg.norm(self.p[i] - self.p[j]) >= MIN_SEPARATION for j in chosen + out) and \
                        self.sound(i) and not checker.collides(self.q[i]):
                    out.append(int(i))
            seeds = np.array(out[:SEEDS] if out else idx[:SEEDS] if round_ == 0 else [], dtype=int)
            if len(out) >= n or not len(seeds):  # none accepted from a grown cloud: the region is blocked
                break
            c, start = self.robot.chain, len(self.q)
            self.extend(np.clip(np.repeat(self.q[seeds], PERTURB, 0)
                                + rng.normal(0.0, PERTURB_RAD, (len(seeds) * PERTURB, c.n_joints)), c.lower, c.upper))
        return out[:n]

    def admits(self, obstacle, chosen, keepout: float) -> bool:
        """Whether `obstacle` may join the scene without spoiling the base or any chosen target."""
        if _near_base([obstacle], keepout):
            return False
        checker = self.checker([obstacle])
        return all(self.clear_of(i, [obstacle], checker) for i in chosen)


class _Params:
    """The scene's parameters: given ones are kept, the others drawn; every value used is recorded."""

    def __init__(self, given: dict, rng):
        self.given, self.rng, self.used = given, rng, {}

    def __call__(self, key: str, draw: Callable[[], object]):
        v = self.given[key] if key in self.given else draw()
        self.used[key] = v.item() if isinstance(v, np.generic) else v
        return v

    def note(self, key: str, value):
        """A value derived from the draw (not a parameter), kept for the record."""
        self.used[key] = float(value) if isinstance(value, (float, np.floating)) else value
        return value

    def u(self, key: str, lo: float, hi: float) -> float:
        return float(self(key, lambda: self.rng.uniform(lo, hi)))


class _Frame:
    """The scene's frame: heading d (towards the scene, `yaw` degrees about z from x), lateral l, up z."""

    def __init__(self, par: _Params):
        yaw = float(par("yaw", lambda: float(par.rng.uniform(0.0, 360.0))))
        self.d = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        self.aligned = yaw % 90.0 == 0.0  # then the boxes stay axis-aligned
        if self.aligned:
            self.d = np.round(self.d)
        self.l = np.cross(Z, self.d)

    def coords(self, p):
        return p @ self.d, p @ self.l, p[:, 2]

    def box(self, along, lat, z, s_along, s_lat, s_z) -> Box:
        c = along * self.d + lat * self.l + z * Z
        if self.aligned:
            return Box(c, s_along * np.abs(self.d) + s_lat * np.abs(self.l) + s_z * Z)
        return Box(c, (s_along, s_lat, s_z), np.column_stack([self.d, self.l, Z]))

    def legs(self, along0, along1, lat0, lat1, z0, z1, w=0.04) -> list[Box]:
        return [self.box(a, b, (z0 + z1) / 2, w, w, z1 - z0) for a in (along0 + w / 2, along1 - w / 2)
                for b in (lat0 + w / 2, lat1 - w / 2)]


def _floor(par: _Params) -> tuple[float, list[Box]]:
    if not par("floor", lambda: True):
        return -math.inf, []
    z = par.u("floor_height", -0.6, -0.45)
    return z, [Box((0.0, 0.0, z - 0.01), (1.25, 1.25, 0.02))]


def _cone(par: _Params, default: float) -> float:
    return math.cos(math.radians(float(par("cone", lambda: default))))


def _overlaps(a, b) -> bool:
    (lo_a, hi_a), (lo_b, hi_b) = a.aabb(), b.aabb()
    return bool(np.all(lo_a < hi_b) and np.all(lo_b < hi_a))


def _place(arm: _Arm, chosen, keepout, obstacles, apart, candidates):
    """The first candidate that spoils no target and overlaps none of `apart`, appended to both lists."""
    for o in candidates:
        if not any(_overlaps(o, f) for f in apart) and arm.admits(o, chosen, keepout):
            obstacles.append(o)
            apart.append(o)
            return o
    return None


# -- families: each returns (obstacles, chosen cloud indices), or None when this draw gives no usable scene ---------
def _shelf(rng, arm: _Arm, n, par: _Params, keepout):
    f = _Frame(par)
    z_floor, obstacles = _floor(par)
    boards = int(par("boards", lambda: int(rng.integers(2, 5))))
    depth, width, t = par.u("depth", 0.25, 0.35), par.u("width", 0.6, 1.0), 0.02
    gaps = [float(g) for g in par("gaps", lambda: [float(g) for g in rng.uniform(0.22, 0.38, boards - 1)])]
    cone = _cone(par, 25.0)
    along, lat, z = f.coords(arm.p)
    anchors = np.flatnonzero((arm.n @ f.d >= cone) & (along >= 0.35) & (along <= 0.6) & (np.abs(lat) <= 0.3)
                             & (z >= max(z_floor + 0.08, -0.45)) & (z <= 0.5))
    if boards < 2 or len(gaps) != boards - 1 or min(gaps) < 0.12:
        raise ValueError(f"workcell parameters boards, gaps: at least 2 boards and boards - 1 gaps of at least "
                         f"0.12 m, got {boards} and {gaps}")
    if not len(anchors):
        return None
    a = rng.choice(anchors)
    front = par.note("front", along[a] - rng.uniform(0.04, depth - 0.04))
    centre = par.note("centre", lat[a] + rng.uniform(-1, 1) * (width / 2 - 0.06))
    bay = int(rng.integers(boards - 1))
    z0 = z[a] - rng.uniform(0.05, gaps[bay] - 0.05) - sum(gaps[:bay])
    heights = par.note("heights", [float(h) for h in z0 + np.concatenate([[0.0], np.cumsum(gaps)])])
    if front < 0.25 or heights[0] < z_floor + t / 2 or heights[-1] > 0.6:
        return None
    bottom, top = (z_floor if math.isfinite(z_floor) else heights[0] - t / 2), heights[-1] + t / 2
    mid = (bottom + top) / 2
    obstacles += [f.box(front + depth / 2, centre, h, depth, width, t) for h in heights]
    obstacles += [f.box(front + depth / 2, centre + s * (width + t) / 2, mid, depth, t, top - bottom) for s in (-1, 1)]
    obstacles.append(f.box(front + depth + t / 2, centre, mid, t, width + 2 * t, top - bottom))

    def want(p, nrm):  # between two boards, inside the shelf, pointing in
        al, la, zz = f.coords(p)
        bay = np.any([(zz >= lo + t / 2 + 0.03) & (zz <= hi - t / 2 - 0.03) for lo, hi in zip(heights, heights[1:])], 0)
        return (nrm @ f.d >= cone) & bay & (al >= front + 0.03) & (al <= front + depth - 0.03) & \
            (np.abs(la - centre) <= width / 2 - 0.04)
    return None if _near_base(obstacles, keepout) else (obstacles, arm.pick(rng, want, obstacles, n))


def _table(rng, arm: _Arm, n, par: _Params, keepout):
    f = _Frame(par)
    z_floor, obstacles = _floor(par)
    depth, width, thick = par.u("depth", 0.4, 0.6), par.u("width", 0.7, 1.1), par.u("thickness", 0.02, 0.04)
    cone = _cone(par, 20.0)
    along, lat, z = f.coords(arm.p)
    anchors = np.flatnonzero((arm.n[:, 2] <= -cone) & (along >= 0.35) & (along <= 0.6) & (np.abs(lat) <= 0.35)
                             & (z >= z_floor + 0.35) & (z <= 0.25))
    if not len(anchors):
        return None
    a = rng.choice(anchors)
    top = par.note("top", z[a] - rng.uniform(0.012, 0.2))
    front = par.note("front", along[a] - rng.uniform(0.06, depth - 0.06))
    centre = par.note("centre", lat[a] + rng.uniform(-1, 1) * (width / 2 - 0.06))
    obstacles.append(f.box(front + depth / 2, centre, top - thick / 2, depth, width, thick))
    if math.isfinite(z_floor):
        obstacles += f.legs(front, front + depth, centre - width / 2, centre + width / 2, z_floor, top - thick)
    if front < 0.25 or _near_base(obstacles, keepout):
        return None

    def want(p, nrm):  # above the table top, tool pointing down
        al, la, zz = f.coords(p)
        return (nrm[:, 2] <= -cone) & (al >= front + 0.05) & (al <= front + depth - 0.05) & \
            (np.abs(la - centre) <= width / 2 - 0.05) & (zz >= top + 0.012) & (zz <= top + 0.2)
    chosen = arm.pick(rng, want, obstacles, n)
    if len(chosen) < n:
        return obstacles, chosen

    def on_table(x, y, h, k=3):  # object footprints about (x, y), shrinking, inside the table top
        for shrink in np.linspace(1.0, 0.35, k):
            sa, sl = rng.uniform(0.04, 0.12, 2) * shrink
            ca, cl = x + rng.uniform(-0.3, 0.3) * sa, y + rng.uniform(-0.3, 0.3) * sl
            if abs(ca - front - depth / 2) <= (depth - sa) / 2 and abs(cl - centre) <= (width - sl) / 2:
                yield f.box(ca, cl, top + h / 2, sa, sl, h)

    objects = []
    for i in chosen:  # an object under each grasp, its top just below the tool tip
        h = arm.p[i, 2] - top - rng.uniform(0.012, 0.03)
        if h >= 0.02:
            _place(arm, chosen, keepout, obstacles, objects, on_table(arm.p[i] @ f.d, arm.p[i] @ f.l, h))
    for _ in range(int(par("clutter", lambda: int(rng.integers(0, 4))))):  # objects nobody picks
        x, y = front + rng.uniform(0.05, depth - 0.05), centre + rng.uniform(-1, 1) * (width / 2 - 0.05)
        _place(arm, chosen, keepout, obstacles, objects, on_table(x, y, rng.uniform(0.03, 0.15), 6))
    par.note("objects", len(objects))
    return obstacles, chosen


def _bins(rng, arm: _Arm, n, par: _Params, keepout):
    f = _Frame(par)
    z_floor, obstacles = _floor(par)
    count = int(par("bins", lambda: int(rng.integers(min(3, math.ceil(n / 5)), 4))))  # about 5 targets fit in a bin
    wall, cone = par.u("wall", 0.01, 0.02), _cone(par, 30.0)
    along, lat, z = f.coords(arm.p)
    region = (arm.n[:, 2] <= -cone) & (along >= 0.3) & (along <= 0.6) & (np.abs(lat) <= 0.45) & \
        (z >= z_floor + 0.3) & (z <= 0.2)
    bins, zb = [], None  # (along, lateral, size along, size lateral, height), all on one stand at height zb
    for _ in range(count * 20):
        idx = np.flatnonzero(region if zb is None else region & (z >= zb + wall + 0.03) & (z <= zb + 0.22))
        if len(bins) == count or not len(idx):
            break
        a = rng.choice(idx)
        sa, sl, h = rng.uniform(0.24, 0.38), rng.uniform(0.24, 0.38), rng.uniform(0.12, 0.25)
        base = zb if zb is not None else z[a] - rng.uniform(wall + 0.03, h - 0.03)
        ca = along[a] + rng.uniform(-1, 1) * (sa / 2 - wall - 0.04)
        cl = lat[a] + rng.uniform(-1, 1) * (sl / 2 - wall - 0.04)
        if base + wall + 0.03 <= z[a] <= base + h - 0.03 and ca - sa / 2 >= 0.25 and \
                all(abs(ca - b[0]) >= (sa + b[2]) / 2 + 0.03 or abs(cl - b[1]) >= (sl + b[3]) / 2 + 0.03 for b in bins):
            bins.append((float(ca), float(cl), float(sa), float(sl), float(h)))
            zb = base
    if not bins:
        return None
    par.note("stand", zb)
    par.note("placed", [list(b) for b in bins])
    for ca, cl, sa, sl, h in bins:
        obstacles.append(f.box(ca, cl, zb + wall / 2, sa, sl, wall))
        obstacles += [f.box(ca + s * (sa - wall) / 2, cl, zb + wall + h / 2, wall, sl, h) for s in (-1, 1)]
        obstacles += [f.box(ca, cl + s * (sl - wall) / 2, zb + wall + h / 2, sa - 2 * wall, wall, h) for s in (-1, 1)]
    lo_a, hi_a = min(b[0] - b[2] / 2 for b in bins) - 0.04, max(b[0] + b[2] / 2 for b in bins) + 0.04
    lo_l, hi_l = min(b[1] - b[3] / 2 for b in bins) - 0.04, max(b[1] + b[3] / 2 for b in bins) + 0.04
    obstacles.append(f.box((lo_a + hi_a) / 2, (lo_l + hi_l) / 2, zb - 0.015, hi_a - lo_a, hi_l - lo_l, 0.03))
    if math.isfinite(z_floor) and zb - 0.03 > z_floor + 0.02:
        obstacles += f.legs(lo_a, hi_a, lo_l, hi_l, z_floor, zb - 0.03)
    if _near_base(obstacles, keepout):
        return None

    def in_bins(which):  # inside the bins `which`, below their rims, tool pointing down
        def want(p, nrm):
            al, la, zz = f.coords(p)
            return (nrm[:, 2] <= -cone) & (zz >= zb + wall + 0.02) & np.any(
                [(np.abs(al - ca) <= sa / 2 - wall - 0.03) & (np.abs(la - cl) <= sl / 2 - wall - 0.03)
                 & (zz <= zb + wall + h - 0.01) for ca, cl, sa, sl, h in which], 0)
        return want
    chosen = []
    for b in bins:  # a target in every bin first, then anywhere in the bins
        got = arm.pick(rng, in_bins([b]), obstacles, min(max(1, n // len(bins)), n - len(chosen)), chosen)
        if not got:
            return None
        chosen += got
    return obstacles, chosen + arm.pick(rng, in_bins(bins), obstacles, n - len(chosen), chosen)


def _wall(rng, arm: _Arm, n, par: _Params, keepout):
    f = _Frame(par)
    z_floor, obstacles = _floor(par)
    ground = z_floor if math.isfinite(z_floor) else -0.625
    kind = str(par("kind", lambda: str(rng.choice(["wall", "pillar"]))))
    pos, centre = par.u("distance", 0.3, 0.55), par.u("offset", -0.2, 0.2)
    if kind == "wall":
        th, w, top = par.u("thickness", 0.02, 0.06), par.u("width", 0.5, 1.2), par.u("height", -0.1, 0.4)
        obstacles.append(f.box(pos, centre, (ground + top) / 2, th, w, top - ground))
        sides = [lambda al, la, zz: (al >= pos + th / 2 + 0.05) & (al <= pos + 0.45) & (np.abs(la - centre) <= w / 2)
                 & (zz <= top - 0.03),  # behind the wall, below its top
                 lambda al, la, zz: (al <= pos - th / 2 - 0.05) & (al >= 0.15) & (np.abs(la - centre) <= w / 2 + 0.2)]
    elif kind == "pillar":
        r = par.u("radius", 0.04, 0.1)
        obstacles.append(Cylinder(pos * f.d + centre * f.l + (ground + 0.625) / 2 * Z, r, 0.625 - ground, Z))
        sides = [lambda al, la, zz, k=k: (al >= pos - 0.1) & (al <= pos + 0.3) & (k * (la - centre) >= r + 0.05)
                 & (k * (la - centre) <= 0.5) for k in (-1, 1)]  # beside the pillar, on either side
    else:
        raise ValueError(f"workcell parameter kind: wall or pillar, got {kind!r}")
    if _near_base(obstacles, keepout):
        return None

    def on(which):
        return lambda p, nrm: (p[:, 2] >= ground + 0.05) & (np.linalg.norm(p, axis=1) <= 1.0) & \
            np.any([side(*f.coords(p)) for side in which], 0)
    chosen = arm.pick(rng, on(sides[:1]), obstacles, (n + 1) // 2)
    chosen += arm.pick(rng, on(sides[1:]), obstacles, n - len(chosen), chosen)
    return obstacles, chosen + arm.pick(rng, on(sides), obstacles, n - len(chosen), chosen)


def _random_rotation(rng) -> np.ndarray:
    u, phi = rng.normal(size=3), rng.uniform(0, 2 * math.pi)
    c, s = math.cos(phi), math.sin(phi)
    return rotation_about(u / np.linalg.norm(u)) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _random_shape(rng, centre, thin: float, rounded: float):
    """A box (turned half the time), or with probability `rounded` a sphere or a cylinder; thin with probability
    `thin` (a board, a disc)."""
    is_thin = rng.random() < thin
    if rng.random() < rounded:
        if rng.random() < 0.5:
            return Sphere(centre, math.exp(rng.uniform(math.log(0.03), math.log(0.2))))
        u = rng.normal(size=3)
        if is_thin:
            return Cylinder(centre, rng.uniform(0.08, 0.25), rng.uniform(0.01, 0.03), u / np.linalg.norm(u))
        return Cylinder(centre, math.exp(rng.uniform(math.log(0.02), math.log(0.12))), rng.uniform(0.1, 0.6),
                        u / np.linalg.norm(u))
    size = np.exp(rng.uniform(math.log(0.03), math.log(0.4), 3))
    if is_thin:  # one thin side, two long ones
        size = np.maximum(size, rng.uniform(0.15, 0.5, 3))
        size[int(rng.integers(3))] = rng.uniform(0.01, 0.03)
    return Box(centre, size, _random_rotation(rng) if rng.random() < 0.5 else None)


def _random_boxes(rng, arm: _Arm, n, par: _Params, keepout):
    count, thin = int(par("boxes", lambda: int(rng.integers(4, 11)))), float(par("thin", lambda: 0.35))
    rounded = float(par("rounded", lambda: 0.3))
    chosen = arm.pick(rng, lambda p, nrm: np.all(np.abs(p) <= 0.9, axis=1) &
                      (np.linalg.norm(p, axis=1) >= keepout + 0.1), [], n)
    if len(chosen) < n:
        return None
    obstacles: list = []
    for _ in range(count):  # mostly near a target, where the witness arm is not
        for _ in range(40):
            u = rng.normal(size=3)
            c = np.clip(arm.p[rng.choice(chosen)] + u / np.linalg.norm(u) * rng.uniform(0.05, 0.3), -0.6, 0.6) \
                if rng.random() < 0.7 else rng.uniform(-0.6, 0.6, 3)
            if _place(arm, chosen, keepout, obstacles, [], [_random_shape(rng, c, thin, rounded)]):
                break
    par.note("placed", len(obstacles))
    return obstacles, chosen


FAMILIES: dict[str, tuple[Callable, set[str]]] = {
    "shelf": (_shelf, {"yaw", "floor", "floor_height", "boards", "depth", "width", "gaps", "cone"}),
    "table": (_table, {"yaw", "floor", "floor_height", "depth", "width", "thickness", "cone", "clutter"}),
    "bins": (_bins, {"yaw", "floor", "floor_height", "bins", "wall", "cone"}),
    "wall": (_wall, {"yaw", "floor", "floor_height", "kind", "distance", "offset", "thickness", "width", "height",
                     "radius"}),
    "random-boxes": (_random_boxes, {"boxes", "thin", "rounded"}),
}


def build_workcell(family: str, rng: np.random.Generator, module_set, n_targets: int = 10, name: str | None = None,
                   **params) -> Workcell:
    """A workcell of `family` with `n_targets` targets, and the witness arm that reaches them all."""
    if family not in FAMILIES:
        raise ValueError(f"unknown workcell family {family!r} (families: {', '.join(FAMILIES)})")
    builder, allowed = FAMILIES[family]
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ValueError(f"workcell {family}: unknown parameter {unknown[0]} "
                         f"(parameters: {', '.join(sorted(allowed))})")
    if n_targets < 1:
        raise ValueError(f"workcell {family}: n_targets must be >= 1, got {n_targets}")
    torque, keepout = torque_checked(module_set), base_keepout(module_set)
    for attempt in range(ARMS * SCENES_PER_ARM):
        if attempt % SCENES_PER_ARM == 0:
            arm = _witness_arm(rng, module_set, torque)
        par = _Params(params, rng)
        built = builder(rng, arm, n_targets, par, keepout)
        if built is not None and len(built[1]) == n_targets:
            return _finish(family, arm, built[1], built[0], par.used, keepout, name or family, module_set)
    raise ValueError(f"workcell {family}: no scene with {n_targets} reachable targets found for {module_set.name} "
                       f"({ARMS} witness arms tried)")


def _witness_arm(rng, ms, torque: bool) -> _Arm:
    for _ in range(1000):
        a = random_arrangement(ms, rng, n_joints=int(rng.integers(WITNESS_JOINTS[0], WITNESS_JOINTS[1] + 1)))
        if WITNESS_REACH[0] <= Chain.of(a).reach <= WITNESS_REACH[1]:
            return _Arm(a, rng, CLOUD, torque)
    raise ValueError(f"set {ms.name} has no arrangement with {WITNESS_JOINTS} joints of reach {WITNESS_REACH} m")


def _finish(family, arm: _Arm, chosen, obstacles, scene, keepout, name, ms) -> Workcell:
    """Re-check every claim of the construction, then build the task as a task file is loaded."""
    if _near_base(obstacles, keepout):
        raise AssertionError("an obstacle reaches into the base's surroundings")
    checker = arm.checker(obstacles)
    if not all(arm.sound(i) and arm.clear_of(i, obstacles, checker) for i in chosen):
        raise AssertionError("a witness configuration is not clear of the scene")
    kinds = {k: tuple(o for o in obstacles if o.kind == k) for k in ("box", "sphere", "cylinder")}
    task = Task(tuple(Target(arm.p[i], arm.n[i]) for i in chosen), boxes=kinds["box"], spheres=kinds["sphere"],
                cylinders=kinds["cylinder"], name=name, module_set=ms.name)
    task = Task.from_dict(task.to_dict())
    witness = Witness(arm.arrangement, tuple(tuple(float(x) for x in arm.q[i]) for i in chosen))
    return Workcell(task, witness, family, dict(scene))


def generate_workcell(family: str, rng: np.random.Generator, module_set, n_targets: int = 10, **params) -> Task:
    """The task of `build_workcell` (which also returns the witness)."""
    return build_workcell(family, rng, module_set, n_targets, **params).task


def set_rng(family: str, seed: int, index: int) -> np.random.Generator:
    """The random stream of set `index` of `seed` in `family`: each set can be regenerated alone."""
    return np.random.default_rng([int(seed), int(index), zlib.crc32(family.encode())])


def generate_workcell_files(outdir: str | Path, family: str, seed: int, count: int, module_set, n_targets: int = 10,
                            **params) -> list[Path]:
    """Write `count` task files `set-000.json` ... and their witnesses `witnesses/set-000.json`; same seed, same files."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(count):
        wc = build_workcell(family, set_rng(family, seed, i), module_set, n_targets,
                            name=f"{family}-seed{seed}-set{i:03d}", **params)
        path = outdir / f"set-{i:03d}.json"
        wc.task.save(path)
        save_data_file({**wc.witness_dict(), "seed": seed, "index": i}, witness_path(path))
        paths.append(path)
    return paths
