"""Tasks: workspace targets (position and tool axis, or full pose), obstacles, tolerances and cost weights. Tasks are
data. Over 400 lines: the value types of a task and their file form (its bounds and checks are in `taskfile.py`),
plus the protocol's random tasks, the one place random tasks are drawn."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .files import DataFileError, key_text, load_data_file, save_data_file
from .obstacles import Cylinder, Obstacle, Sphere
from .rotations import angle_between, orthonormal, quaternion_matrix, rotation_problem
from .taskfile import (TaskError, _number, _numbers, _unit, check_bounds, check_placement, check_sizes, grid_shape,
                       restarts_value)

DEFAULT_GRID = {"origin": (-0.625, -0.625, -0.625), "voxel_size": 0.25, "shape": (5, 5, 5)}
DEFAULT_TOLERANCE = {"position": 0.01, "axis": 0.01, "orientation": 0.01}  # m; 1 - cos; rad (full-pose targets)
DEFAULT_WEIGHTS = {"joints": 0.025, "mass": 0.1}
DEFAULT_RESTARTS = 16


def _mapping(d, where: str, allowed: set[str]) -> dict:
    if not isinstance(d, dict):
        raise TaskError(where, f"expected a mapping, got {type(d).__name__}")
    unknown = sorted(set(d) - allowed, key=str)
    if unknown:
        key = key_text(unknown[0])
        raise TaskError(f"{where}.{key}" if where else key, f"unknown key (allowed: {', '.join(sorted(allowed))})")
    return d


def _rotation(d: dict, where: str) -> np.ndarray | None:
    """The rotation of a mapping's `orientation` (3x3, rows) or `quaternion` ([w, x, y, z]) key; None if neither."""
    if "orientation" in d and "quaternion" in d:
        raise TaskError(f"{where}.quaternion", "give an orientation or a quaternion, not both")
    if "quaternion" in d:
        return quaternion_matrix(_unit(_numbers(d["quaternion"], 4, f"{where}.quaternion"), f"{where}.quaternion"))
    if "orientation" not in d:
        return None
    raw = d["orientation"]
    if not isinstance(raw, list) or len(raw) != 3 or not all(isinstance(row, list) for row in raw):
        raise TaskError(f"{where}.orientation", f"expected a 3x3 rotation matrix (three rows), got {raw!r}")
    R = np.array([_numbers(row, 3, f"{where}.orientation[{i}]") for i, row in enumerate(raw)])
    problem = rotation_problem(R)
    if problem:
        raise TaskError(f"{where}.orientation", problem)
    return R


@dataclass(frozen=True, eq=False)
class Target:
    """A position and tool axis n; or a full pose, when `orientation` (the tool frame's 3x3 rotation) is given, whose
    z axis is then the tool axis."""

    position: np.ndarray
    axis: np.ndarray | None = None  # unit tool axis n
    orientation: np.ndarray | None = None

    def __post_init__(self):
        p = np.array(self.position, dtype=float)
        R = None
        if self.orientation is not None:
            problem = rotation_problem(self.orientation)
            if problem:
                raise TaskError("orientation", problem)
            R = orthonormal(self.orientation)
            if self.axis is not None and np.linalg.norm(_unit(self.axis, "axis") - R[:, 2]) > 1e-6:
                raise TaskError("axis", "differs from the z axis of the orientation")
            R.setflags(write=False)
            object.__setattr__(self, "orientation", R)
        elif self.axis is None:
            raise TaskError("axis", "missing (a target needs an axis or an orientation)")
        n = _unit(R[:, 2] if R is not None else self.axis, "axis")  # an axis already unit is kept bit for bit
        p.setflags(write=False)
        n.setflags(write=False)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "axis", n)

    @property
    def vector(self) -> np.ndarray:
        """[p, n]: what the DQN sees, for a full-pose target too (n = the orientation's z axis)."""
        return np.concatenate([self.position, self.axis])

    @property
    def full_pose(self) -> bool:
        return self.orientation is not None

    def errors(self, T) -> tuple[float, float, float | None]:
        """(position error |p_EE - p| in m, axis error 1 - n . n_EE, orientation error: the geodesic angle in rad
        between the tool frame and the target orientation, None for a position + axis target) of a tip pose T."""
        T = np.asarray(T, dtype=float)
        ep = float(np.linalg.norm(T[:3, 3] - self.position))
        ea = 1.0 - float(T[:3, 2] @ self.axis)
        return ep, ea, (angle_between(self.orientation, T[:3, :3]) if self.orientation is not None else None)

    def to_dict(self) -> dict:
        d = {"position": [float(x) for x in self.position], "axis": [float(x) for x in self.axis]}
        if self.orientation is not None:
            d["orientation"] = [[float(x) for x in row] for row in self.orientation]
        return d


@dataclass(frozen=True, eq=False)
class Box(Obstacle):
    """A box obstacle (see `modsyn.obstacles` for the interface all obstacles share); axis-aligned unless rotated."""

    center: np.ndarray
    size: np.ndarray
    orientation: np.ndarray | None = None  # 3x3: the box's axes in the world
    kind = "box"

    def __post_init__(self):
        c = np.array(self.center, dtype=float)
        s = np.array(self.size, dtype=float)
        c.setflags(write=False)
        s.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "size", s)
        if self.orientation is not None:
            R = orthonormal(self.orientation)
            R.setflags(write=False)
            object.__setattr__(self, "orientation", R)

    @property
    def rotation(self) -> np.ndarray:
        return np.eye(3) if self.orientation is None else self.orientation

    @property
    def dims(self) -> tuple[float, ...]:
        return tuple(float(x) for x in self.size)

    def coal(self):
        import coal  # only where collisions are checked: task files load without it
        return coal.Box(*self.size)

    def contains(self, p):
        inside = np.all(np.abs(self.local(p)) <= self.size / 2, axis=-1)
        return bool(inside) if np.ndim(inside) == 0 else inside

    def to_dict(self) -> dict:
        d = {"center": [float(x) for x in self.center], "size": [float(x) for x in self.size]}
        if self.orientation is not None:
            d["orientation"] = [[float(x) for x in row] for row in self.orientation]
        return d


@dataclass(frozen=True, eq=False)
class Grid:
    """A voxel occupancy grid; voxel (i, j, k) spans origin + voxel_size * [i, i+1] x [j, j+1] x [k, k+1]."""

    origin: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_GRID["origin"]))
    voxel_size: float = DEFAULT_GRID["voxel_size"]
    shape: tuple[int, int, int] = DEFAULT_GRID["shape"]
    occupied: tuple[tuple[int, int, int], ...] = ()

    def __post_init__(self):
        o = np.array(self.origin, dtype=float)
        o.setflags(write=False)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "shape", tuple(int(s) for s in self.shape))
        object.__setattr__(self, "occupied", tuple(sorted({tuple(int(i) for i in v) for v in self.occupied})))

    def voxel_of(self, p) -> tuple[int, int, int] | None:
        ijk = np.floor((np.asarray(p, dtype=float) - self.origin) / self.voxel_size).astype(int)
        if np.any(ijk < 0) or np.any(ijk >= np.array(self.shape)):
            return None
        return tuple(int(i) for i in ijk)

    def voxel_box(self, ijk) -> Box:
        c = self.origin + (np.asarray(ijk, dtype=float) + 0.5) * self.voxel_size
        return Box(c, np.full(3, self.voxel_size))

    def to_dict(self) -> dict:
        return {"origin": [float(x) for x in self.origin], "voxel_size": self.voxel_size, "shape": list(self.shape),
                "occupied": [list(v) for v in self.occupied]}


@dataclass(frozen=True, eq=False)
class Task:
    """A design task. Tolerances: eps_p (m), eps_n (1 - cos of the axis angle) and, for full-pose targets, eps_r (rad,
    the geodesic angle to the target orientation, which then replaces the axis check); weights w_J, w_M of eq. (5).
    `base`: the 4x4 pose of the robot's base in the world (None: at the origin)."""

    targets: tuple[Target, ...]
    grid: Grid = field(default_factory=Grid)
    boxes: tuple[Box, ...] = ()
    eps_p: float = DEFAULT_TOLERANCE["position"]
    eps_n: float = DEFAULT_TOLERANCE["axis"]
    w_joints: float = DEFAULT_WEIGHTS["joints"]
    w_mass: float = DEFAULT_WEIGHTS["mass"]
    payload: float = 0.0
    restarts: int = DEFAULT_RESTARTS
    name: str = "task"
    module_set: str | None = None
    eps_r: float = DEFAULT_TOLERANCE["orientation"]
    base: np.ndarray | None = None
    spheres: tuple[Sphere, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    checks: tuple[str, ...] = ()  # evaluators the task asks for beyond IK (e.g. "torque": a CoBRA tau constraint)

    def __post_init__(self):
        object.__setattr__(self, "targets", tuple(self.targets))
        object.__setattr__(self, "boxes", tuple(self.boxes))
        object.__setattr__(self, "spheres", tuple(self.spheres))
        object.__setattr__(self, "cylinders", tuple(self.cylinders))
        object.__setattr__(self, "checks", tuple(self.checks))
        if self.base is not None:
            B = np.array(self.base, dtype=float)
            problem = rotation_problem(B[:3, :3]) if B.shape == (4, 4) else "expected a 4x4 pose"
            if problem:
                raise TaskError("base", problem)
            B[:3, :3] = orthonormal(B[:3, :3])
            B.setflags(write=False)
            object.__setattr__(self, "base", B)
        if not self.targets:
            raise TaskError("targets", "a task needs at least one target")

    # -- derived views ---------------------------------------------------------------------------------------------
    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """Every obstacle (see `modsyn.obstacles` for their interface): the occupied voxels first (as boxes), then
        the boxes, the spheres and the cylinders."""
        return tuple(self.grid.voxel_box(v) for v in self.grid.occupied) + self.boxes + self.spheres + self.cylinders

    def errors(self, target: Target, T) -> tuple[float, float, float | None]:
        return target.errors(T)

    def reached(self, target: Target, T) -> bool:
        """The reach rule: position within eps_p, and the orientation within eps_r (full pose) or else the axis
        within eps_n."""
        return self.within(target.errors(T))

    def within(self, errors) -> bool:
        ep, ea, er = errors
        return ep <= self.eps_p and (er <= self.eps_r if er is not None else ea <= self.eps_n)

    def error_score(self, errors) -> float:
        """Pose error in tolerances (1 + 1 at the edge of both): the order in which IK solutions are tried."""
        ep, ea, er = errors
        return ep / self.eps_p + (er / self.eps_r if er is not None else ea / self.eps_n)

    def occupancy(self) -> np.ndarray:
        """The grid the DQN sees: the occupied voxels, plus every voxel whose centre lies inside a box.

        Sampling at voxel centres keeps a thin shelf board from blacking out the whole layer of voxels it crosses,
        targets included (in training, target voxels are always free); the boxes stay exact for collision checks.
        Computed once per task: the DQN heuristic asks for it at every node it expands."""
        cached = self.__dict__.get("_occupancy")
        if cached is not None:
            return cached
        g = self.grid
        occ = np.zeros(g.shape, dtype=np.float32)
        for v in g.occupied:
            occ[v] = 1.0
        shapes = self.boxes + self.spheres + self.cylinders
        if shapes:
            centres = g.origin + (np.stack(np.meshgrid(*[np.arange(n) for n in g.shape], indexing="ij"), -1)
                                  + 0.5) * g.voxel_size
            for b in shapes:
                occ[b.contains(centres)] = 1.0
        occ.setflags(write=False)
        self.__dict__["_occupancy"] = occ
        return occ

    @property
    def target_array(self) -> np.ndarray:
        """N_T x 6 array of [p, n]."""
        return np.array([t.vector for t in self.targets])

    def cost(self, arrangement) -> float:
        return arrangement.cost(self.w_joints, self.w_mass)

    def with_targets(self, targets) -> "Task":
        return replace(self, targets=tuple(targets))

    def in_base_frame(self) -> "Task":
        """The same task seen from the robot's base: targets and obstacles expressed in the base frame, base None
        (itself when the base is the origin). For what knows only robots at the origin (a heuristic trained there):
        the occupied voxels become turned boxes in an empty grid."""
        if self.base is None:
            return self
        cached = self.__dict__.get("_in_base_frame")
        if cached is not None:
            return cached
        R, t = self.base[:3, :3], self.base[:3, 3]
        local = lambda p: R.T @ (np.asarray(p, dtype=float) - t)  # noqa: E731
        targets = [Target(local(g.position), R.T @ g.axis, None if g.orientation is None else R.T @ g.orientation)
                   for g in self.targets]
        voxels = tuple(self.grid.voxel_box(v) for v in self.grid.occupied)
        boxes = tuple(Box(local(b.center), b.size, R.T @ b.rotation) for b in voxels + self.boxes)
        spheres = tuple(Sphere(local(o.center), o.radius) for o in self.spheres)
        cylinders = tuple(Cylinder(local(o.center), o.radius, o.length, R.T @ o.axis) for o in self.cylinders)
        out = replace(self, targets=tuple(targets), grid=Grid(self.grid.origin, self.grid.voxel_size, self.grid.shape),
                      boxes=boxes, spheres=spheres, cylinders=cylinders, base=None)
        self.__dict__["_in_base_frame"] = out
        return out

    # -- files -----------------------------------------------------------------------------------------------------
    KEYS = {"name", "module_set", "targets", "obstacles", "tolerance", "weights", "payload", "restarts", "base",
            "checks"}

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"name": self.name}
        if self.module_set:
            d["module_set"] = self.module_set
        d["targets"] = [t.to_dict() for t in self.targets]
        d["obstacles"] = {"grid": self.grid.to_dict(), "boxes": [b.to_dict() for b in self.boxes]}
        for key in ("spheres", "cylinders"):
            if getattr(self, key):
                d["obstacles"][key] = [o.to_dict() for o in getattr(self, key)]
        d["tolerance"] = {"position": self.eps_p, "axis": self.eps_n}
        if any(t.full_pose for t in self.targets) or self.eps_r != DEFAULT_TOLERANCE["orientation"]:
            d["tolerance"]["orientation"] = self.eps_r
        if self.base is not None:
            d["base"] = {"position": [float(x) for x in self.base[:3, 3]],
                         "orientation": [[float(x) for x in row] for row in self.base[:3, :3]]}
        d["weights"] = {"joints": self.w_joints, "mass": self.w_mass}
        d["payload"] = self.payload
        d["restarts"] = self.restarts
        if self.checks:
            d["checks"] = list(self.checks)
        return d

    @classmethod
    def from_dict(cls, d: Any) -> "Task":
        """Validate and build; every refusal names the field (`targets[2].axis: ...`)."""
        d = _mapping(d, "", cls.KEYS)
        check_sizes(d)
        name = d.get("name", "task")
        if not isinstance(name, str):
            raise TaskError("name", f"expected a string, got {name!r}")
        module_set = d.get("module_set")
        if module_set is not None and not isinstance(module_set, str):
            raise TaskError("module_set", f"expected a module set name, got {module_set!r}")
        if "targets" not in d:
            raise TaskError("targets", "missing (a task needs at least one target)")
        if not isinstance(d["targets"], list) or not d["targets"]:
            raise TaskError("targets", "expected a non-empty list of {position, axis}")
        targets = []
        for i, t in enumerate(d["targets"]):
            where = f"targets[{i}]"
            t = _mapping(t, where, {"position", "axis", "orientation", "quaternion"})
            R = _rotation(t, where)
            for key in ("position",) + (("axis",) if R is None else ()):
                if key not in t:
                    raise TaskError(f"{where}.{key}", "missing")
            p = _numbers(t["position"], 3, f"{where}.position")
            n = _unit(_numbers(t["axis"], 3, f"{where}.axis"), f"{where}.axis") if "axis" in t else None
            if R is not None and n is not None and np.linalg.norm(n - R[:, 2]) > 1e-6:
                raise TaskError(f"{where}.axis", f"differs from the z axis {R[:, 2].tolist()} of the orientation")
            targets.append(Target(p, n, R))

        obstacles = _mapping(d.get("obstacles", {}), "obstacles", {"grid", "boxes", "spheres", "cylinders"})
        g = _mapping(obstacles.get("grid", {}), "obstacles.grid", {"origin", "voxel_size", "shape", "occupied"})
        origin = _numbers(g.get("origin", DEFAULT_GRID["origin"]), 3, "obstacles.grid.origin")
        voxel = _number(g.get("voxel_size", DEFAULT_GRID["voxel_size"]), "obstacles.grid.voxel_size", positive=True)
        shape_raw = g.get("shape", list(DEFAULT_GRID["shape"]))
        shape_t = grid_shape(shape_raw)
        occupied = []
        occ_raw = g.get("occupied", [])
        if not isinstance(occ_raw, list):
            raise TaskError("obstacles.grid.occupied", "expected a list of [i, j, k] voxel indices")
        for k, v in enumerate(occ_raw):
            where = f"obstacles.grid.occupied[{k}]"
            ijk = _numbers(v, 3, where)
            if np.any(ijk != np.round(ijk)):
                raise TaskError(where, f"voxel indices are whole numbers, got {v}")
            if np.any(ijk < 0) or np.any(ijk >= np.array(shape_t)):
                raise TaskError(where, f"voxel {v} is outside the grid of shape {list(shape_t)}")
            occupied.append(tuple(int(i) for i in ijk))
        grid = Grid(origin, voxel, shape_t, tuple(occupied))

        boxes_raw = obstacles.get("boxes", [])
        if not isinstance(boxes_raw, list):
            raise TaskError("obstacles.boxes", "expected a list of {center, size}")
        boxes = []
        for k, b in enumerate(boxes_raw):
            where = f"obstacles.boxes[{k}]"
            b = _mapping(b, where, {"center", "size", "orientation", "quaternion"})
            for key in ("center", "size"):
                if key not in b:
                    raise TaskError(f"{where}.{key}", "missing")
            c = _numbers(b["center"], 3, f"{where}.center")
            s = _numbers(b["size"], 3, f"{where}.size")
            if np.any(s <= 0):
                raise TaskError(f"{where}.size", f"sizes must be positive, got {b['size']}")
            boxes.append(Box(c, s, _rotation(b, where)))
        spheres, cylinders = [], []
        for key, keys in (("spheres", ("center", "radius")), ("cylinders", ("center", "radius", "length"))):
            raw = obstacles.get(key, [])
            if not isinstance(raw, list):
                raise TaskError(f"obstacles.{key}", f"expected a list of {{{', '.join(keys)}}}")
            for k, o in enumerate(raw):
                where = f"obstacles.{key}[{k}]"
                o = _mapping(o, where, set(keys) | ({"axis"} if key == "cylinders" else set()))
                for kk in keys:
                    if kk not in o:
                        raise TaskError(f"{where}.{kk}", "missing")
                c = _numbers(o["center"], 3, f"{where}.center")
                r = _number(o["radius"], f"{where}.radius", positive=True)
                if key == "spheres":
                    spheres.append(Sphere(c, r))
                    continue
                length = _number(o["length"], f"{where}.length", positive=True)
                axis = _unit(_numbers(o.get("axis", [0, 0, 1]), 3, f"{where}.axis"), f"{where}.axis")
                cylinders.append(Cylinder(c, r, length, axis))

        tol = _mapping(d.get("tolerance", {}), "tolerance", {"position", "axis", "orientation"})
        eps_p = _number(tol.get("position", DEFAULT_TOLERANCE["position"]), "tolerance.position", positive=True)
        eps_n = _number(tol.get("axis", DEFAULT_TOLERANCE["axis"]), "tolerance.axis", positive=True)
        eps_r = _number(tol.get("orientation", DEFAULT_TOLERANCE["orientation"]), "tolerance.orientation",
                        positive=True)
        base = None
        if d.get("base") is not None:
            b = _mapping(d["base"], "base", {"position", "orientation", "quaternion"})
            R = _rotation(b, "base")
            base = np.eye(4)
            base[:3, :3] = np.eye(3) if R is None else R
            base[:3, 3] = _numbers(b.get("position", [0, 0, 0]), 3, "base.position")
        w = _mapping(d.get("weights", {}), "weights", {"joints", "mass"})
        w_j = _number(w.get("joints", DEFAULT_WEIGHTS["joints"]), "weights.joints", nonnegative=True)
        w_m = _number(w.get("mass", DEFAULT_WEIGHTS["mass"]), "weights.mass", nonnegative=True)
        payload = _number(d.get("payload", 0.0), "payload", nonnegative=True)
        restarts = restarts_value(d.get("restarts", DEFAULT_RESTARTS))
        checks = d.get("checks", [])
        if not isinstance(checks, list) or not all(isinstance(c, str) and c for c in checks):
            raise TaskError("checks", f"expected a list of evaluator names (e.g. [torque]), got {checks!r}")

        task = cls(tuple(targets), grid, tuple(boxes), eps_p, eps_n, w_j, w_m, payload, restarts, name, module_set,
                   eps_r, base, tuple(spheres), tuple(cylinders), tuple(dict.fromkeys(checks)))
        check_bounds(task)
        check_placement(task)
        return task

    @classmethod
    def load(cls, path: str | Path) -> "Task":
        path = Path(path)
        try:
            data = load_data_file(path)
        except DataFileError as e:  # a file-level error (syntax, encoding) has no field: the file is named instead
            raise TaskError(e.field or str(path), f"{e.reason} (in {path})" if e.field else e.reason) from None
        try:
            task = cls.from_dict(data)
        except TaskError as e:
            raise TaskError(e.field, f"{e.args[0].split(': ', 1)[1]} (in {path})") from None
        if task.name == "task" and "name" not in data:
            task = replace(task, name=path.stem)
        return task

    def save(self, path: str | Path) -> None:
        save_data_file(self.to_dict(), Path(path))


def random_axis(rng: np.random.Generator) -> np.ndarray:
    """A target's tool axis as the protocol draws it: each element uniform in [-1, 1] (normalised by `Target`)."""
    while True:
        n = rng.uniform(-1.0, 1.0, 3)
        if np.linalg.norm(n) >= 1e-3:
            return n


def random_target(rng: np.random.Generator, grid: Grid | None = None, occupied=()) -> Target:
    """A training / benchmark target: each element of p and n uniform in [-1, 1], n normalised (section 3.2)."""
    while True:
        p = rng.uniform(-1.0, 1.0, 3)
        n = random_axis(rng)
        if grid is not None and grid.voxel_of(p) in set(occupied):
            continue
        return Target(p, n)


def random_task(rng: np.random.Generator, n_targets: int = 10, max_obstacles: int = 10, name: str = "task",
                module_set: str | None = None) -> Task:
    """The benchmark protocol's task: random targets, 0..max_obstacles occupied voxels, base and target voxels free."""
    grid = Grid()
    targets = [random_target(rng) for _ in range(n_targets)]
    keep_free = {grid.voxel_of(np.zeros(3))} | {grid.voxel_of(t.position) for t in targets}
    free = [v for v in np.ndindex(*grid.shape) if v not in keep_free]
    n_obs = int(rng.integers(0, max_obstacles + 1))
    chosen = [free[i] for i in rng.choice(len(free), size=n_obs, replace=False)] if n_obs else []
    grid = Grid(grid.origin, grid.voxel_size, grid.shape, tuple(chosen))
    return Task(tuple(targets), grid, name=name, module_set=module_set)


def generate_task_files(outdir: str | Path, seed: int, count: int, n_targets: int = 10, max_obstacles: int = 10,
                        module_set: str | None = None) -> list[Path]:
    """Write `count` benchmark task files `set-000.json` ...; the same seed gives the same files."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(count):
        task = random_task(rng, n_targets, max_obstacles, name=f"seed{seed}-set{i:03d}", module_set=module_set)
        path = outdir / f"set-{i:03d}.json"
        task.save(path)
        paths.append(path)
    return paths
