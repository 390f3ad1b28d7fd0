"""Tasks: workspace targets (position and tool axis), obstacles, tolerances and cost weights. Tasks are data."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .files import load_data_file, save_data_file

DEFAULT_GRID = {"origin": (-0.625, -0.625, -0.625), "voxel_size": 0.25, "shape": (5, 5, 5)}
DEFAULT_TOLERANCE = {"position": 0.01, "axis": 0.01}
DEFAULT_WEIGHTS = {"joints": 0.025, "mass": 0.1}
DEFAULT_RESTARTS = 16


class TaskError(ValueError):
    """A task file or task value is malformed; the message starts with the offending field."""

    def __init__(self, field_name: str, reason: str):
        self.field = field_name
        super().__init__(f"{field_name}: {reason}")


def _numbers(value, n: int | None, where: str) -> np.ndarray:
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise TaskError(where, f"expected {'a list of ' + str(n) if n else 'a list of'} numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TaskError(where, f"expected numbers, got {value!r}") from None
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        raise TaskError(where, f"expected {n} numbers, got {arr.size if arr.ndim else 'a scalar'}")
    if not np.all(np.isfinite(arr)):
        raise TaskError(where, f"numbers must be finite, got {list(value)}")
    return arr


def _number(value, where: str, positive=False, nonnegative=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TaskError(where, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise TaskError(where, f"must be finite, got {value!r}")
    if positive and v <= 0:
        raise TaskError(where, f"must be positive, got {value!r}")
    if nonnegative and v < 0:
        raise TaskError(where, f"must be >= 0, got {value!r}")
    return v


def _mapping(d, where: str, allowed: set[str]) -> dict:
    if not isinstance(d, dict):
        raise TaskError(where, f"expected a mapping, got {type(d).__name__}")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise TaskError(f"{where}.{unknown[0]}" if where else unknown[0],
                        f"unknown key (allowed: {', '.join(sorted(allowed))})")
    return d


@dataclass(frozen=True, eq=False)
class Target:
    position: np.ndarray
    axis: np.ndarray  # unit tool axis n

    def __post_init__(self):
        p = np.array(self.position, dtype=float)
        n = np.array(self.axis, dtype=float)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            raise TaskError("axis", "zero vector has no direction")
        if abs(norm - 1.0) > 1e-12:  # an axis that is already unit is kept bit for bit, so save/load round trips
            n = n / norm
        p.setflags(write=False)
        n.setflags(write=False)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "axis", n)

    @property
    def vector(self) -> np.ndarray:
        return np.concatenate([self.position, self.axis])

    def to_dict(self) -> dict:
        return {"position": [float(x) for x in self.position], "axis": [float(x) for x in self.axis]}


@dataclass(frozen=True, eq=False)
class Box:
    center: np.ndarray
    size: np.ndarray

    def __post_init__(self):
        c = np.array(self.center, dtype=float)
        s = np.array(self.size, dtype=float)
        c.setflags(write=False)
        s.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "size", s)

    def contains(self, p) -> bool:
        return bool(np.all(np.abs(np.asarray(p) - self.center) <= self.size / 2))

    def to_dict(self) -> dict:
        return {"center": [float(x) for x in self.center], "size": [float(x) for x in self.size]}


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

    def voxel_center(self, ijk) -> np.ndarray:
        return self.origin + (np.asarray(ijk, dtype=float) + 0.5) * self.voxel_size

    def to_dict(self) -> dict:
        return {"origin": [float(x) for x in self.origin], "voxel_size": self.voxel_size, "shape": list(self.shape),
                "occupied": [list(v) for v in self.occupied]}


@dataclass(frozen=True, eq=False)
class Task:
    """A design task. Tolerances: eps_p (m) and eps_n (1 - cos of the axis angle); weights w_J, w_M of eq. (5)."""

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

    def __post_init__(self):
        object.__setattr__(self, "targets", tuple(self.targets))
        object.__setattr__(self, "boxes", tuple(self.boxes))
        if not self.targets:
            raise TaskError("targets", "a task needs at least one target")

    # -- derived views ---------------------------------------------------------------------------------------------
    @property
    def obstacles(self) -> tuple[Box, ...]:
        """Every obstacle as a box: the occupied voxels first, then the free boxes."""
        return tuple(self.grid.voxel_box(v) for v in self.grid.occupied) + self.boxes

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
        if self.boxes:
            centres = g.origin + (np.stack(np.meshgrid(*[np.arange(n) for n in g.shape], indexing="ij"), -1)
                                  + 0.5) * g.voxel_size
            for b in self.boxes:
                inside = np.all(np.abs(centres - b.center) <= b.size / 2, axis=-1)
                occ[inside] = 1.0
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

    # -- files -----------------------------------------------------------------------------------------------------
    KEYS = {"name", "module_set", "targets", "obstacles", "tolerance", "weights", "payload", "restarts"}

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"name": self.name}
        if self.module_set:
            d["module_set"] = self.module_set
        d["targets"] = [t.to_dict() for t in self.targets]
        d["obstacles"] = {"grid": self.grid.to_dict(), "boxes": [b.to_dict() for b in self.boxes]}
        d["tolerance"] = {"position": self.eps_p, "axis": self.eps_n}
        d["weights"] = {"joints": self.w_joints, "mass": self.w_mass}
        d["payload"] = self.payload
        d["restarts"] = self.restarts
        return d

    @classmethod
    def from_dict(cls, d: Any) -> "Task":
        """Validate and build; every refusal names the field (`targets[2].axis: ...`)."""
        d = _mapping(d, "", cls.KEYS)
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
            t = _mapping(t, where, {"position", "axis"})
            for key in ("position", "axis"):
                if key not in t:
                    raise TaskError(f"{where}.{key}", "missing")
            p = _numbers(t["position"], 3, f"{where}.position")
            n = _numbers(t["axis"], 3, f"{where}.axis")
            if np.linalg.norm(n) < 1e-9:
                raise TaskError(f"{where}.axis", "zero vector has no direction")
            targets.append(Target(p, n))

        obstacles = _mapping(d.get("obstacles", {}), "obstacles", {"grid", "boxes"})
        g = _mapping(obstacles.get("grid", {}), "obstacles.grid", {"origin", "voxel_size", "shape", "occupied"})
        origin = _numbers(g.get("origin", DEFAULT_GRID["origin"]), 3, "obstacles.grid.origin")
        voxel = _number(g.get("voxel_size", DEFAULT_GRID["voxel_size"]), "obstacles.grid.voxel_size", positive=True)
        shape_raw = g.get("shape", list(DEFAULT_GRID["shape"]))
        shape = _numbers(shape_raw, 3, "obstacles.grid.shape")
        if np.any(shape < 1) or np.any(shape != np.round(shape)):
            raise TaskError("obstacles.grid.shape", f"expected three positive whole numbers, got {shape_raw}")
        shape_t = tuple(int(s) for s in shape)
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
            b = _mapping(b, where, {"center", "size"})
            for key in ("center", "size"):
                if key not in b:
                    raise TaskError(f"{where}.{key}", "missing")
            c = _numbers(b["center"], 3, f"{where}.center")
            s = _numbers(b["size"], 3, f"{where}.size")
            if np.any(s <= 0):
                raise TaskError(f"{where}.size", f"sizes must be positive, got {b['size']}")
            boxes.append(Box(c, s))

        tol = _mapping(d.get("tolerance", {}), "tolerance", {"position", "axis"})
        eps_p = _number(tol.get("position", DEFAULT_TOLERANCE["position"]), "tolerance.position", positive=True)
        eps_n = _number(tol.get("axis", DEFAULT_TOLERANCE["axis"]), "tolerance.axis", positive=True)
        w = _mapping(d.get("weights", {}), "weights", {"joints", "mass"})
        w_j = _number(w.get("joints", DEFAULT_WEIGHTS["joints"]), "weights.joints", nonnegative=True)
        w_m = _number(w.get("mass", DEFAULT_WEIGHTS["mass"]), "weights.mass", nonnegative=True)
        payload = _number(d.get("payload", 0.0), "payload", nonnegative=True)
        restarts = d.get("restarts", DEFAULT_RESTARTS)
        if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
            raise TaskError("restarts", f"expected a whole number >= 1, got {restarts!r}")

        task = cls(tuple(targets), grid, tuple(boxes), eps_p, eps_n, w_j, w_m, payload, restarts, name, module_set)
        for i, t in enumerate(task.targets):
            v = grid.voxel_of(t.position)
            if v is not None and v in grid.occupied:
                raise TaskError(f"targets[{i}].position", f"inside the occupied voxel {list(v)}")
            for k, b in enumerate(task.boxes):
                if b.contains(t.position):
                    raise TaskError(f"targets[{i}].position", f"inside obstacles.boxes[{k}]")
        return task

    @classmethod
    def load(cls, path: str | Path) -> "Task":
        path = Path(path)
        data = load_data_file(path)
        try:
            task = cls.from_dict(data)
        except TaskError as e:
            raise TaskError(e.field, f"{e.args[0].split(': ', 1)[1]} (in {path})") from None
        if task.name == "task" and "name" not in data:
            task = replace(task, name=path.stem)
        return task

    def save(self, path: str | Path) -> None:
        save_data_file(self.to_dict(), Path(path))


def random_target(rng: np.random.Generator, grid: Grid | None = None, occupied=()) -> Target:
    """A training / benchmark target: each element of p and n uniform in [-1, 1], n normalised (section 3.2)."""
    while True:
        p = rng.uniform(-1.0, 1.0, 3)
        n = rng.uniform(-1.0, 1.0, 3)
        if np.linalg.norm(n) < 1e-3:
            continue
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
