"""The rules of task values: strict numbers, unit vectors, and the bounds a task must keep. `Task.from_dict` (in
`modsyn.task`) reads the fields; the checks here are the one home of what a valid value is.

Numbers are JSON numbers only: booleans, numeric strings, null and containers are refused, and so are NaN, the
infinities and numbers too large for a float. Every refusal is a `TaskError` naming the field path
(`targets[3].axis`).

The bounds (each a named constant below):

| field                                                  | bound                                                    |
|--------------------------------------------------------|----------------------------------------------------------|
| every position: targets, obstacle centres, base, grid  | each coordinate within +-MAX_POSITION = 100 m            |
| box sizes, sphere and cylinder radii, cylinder lengths | > 0 and <= MAX_SIZE = 200 m                              |
| axes, quaternions                                      | finite, not all zero; normalised (scaled first: no overflow) |
| obstacles.grid.voxel_size                              | MIN_VOXEL_SIZE = 1 mm .. MAX_VOXEL_SIZE = 10 m           |
| obstacles.grid.shape                                   | whole numbers >= 1, at most MAX_VOXELS = 1,000,000 voxels |
| obstacles.grid.occupied                                | at most MAX_VOXELS entries                               |
| obstacles: boxes + spheres + cylinders                 | at most MAX_OBSTACLES = 1,000                            |
| targets                                                | 1 .. MAX_TARGETS = 10,000                                |
| tolerance.position                                     | (0, MAX_TOLERANCE_POSITION = 1 m]                        |
| tolerance.axis (1 - cos of the angle)                  | (0, 2): 2 would accept every direction                   |
| tolerance.orientation (rad)                            | (0, pi): pi would accept every orientation               |
| weights.joints, weights.mass                           | 0 .. MAX_WEIGHT = 1e6 (the cost stays finite)            |
| payload (kg)                                           | 0 .. MAX_PAYLOAD = 1,000 kg                              |
| restarts                                               | a whole number in 1 .. MAX_RESTARTS = 1,000              |
| targets x restarts                                     | at most MAX_SOLVES = 1,000,000 IK problems per robot     |
| name                                                   | a string of at most MAX_NAME = 200 characters            |
| module_set                                             | a non-empty string (a set name or a path)                |

An obstacle (an occupied voxel, a box, a sphere, a cylinder) whose inside holds the robot's base (the origin, or
the task's base position) is refused: every robot would collide. An obstacle that only touches the base, such as a
table whose top is at the base's height, is allowed.
"""
from __future__ import annotations

import math

import numpy as np

MAX_POSITION = 100.0
MAX_SIZE = 200.0
MIN_VOXEL_SIZE = 1e-3
MAX_VOXEL_SIZE = 10.0
MAX_VOXELS = 1_000_000
MAX_OBSTACLES = 1_000
MAX_TARGETS = 10_000
MAX_TOLERANCE_POSITION = 1.0
MAX_TOLERANCE_AXIS = 2.0
MAX_TOLERANCE_ORIENTATION = math.pi
MAX_WEIGHT = 1e6
MAX_PAYLOAD = 1000.0
MAX_RESTARTS = 1000
MAX_SOLVES = 1_000_000
MAX_NAME = 200


class TaskError(ValueError):
    """A task file or task value is malformed; the message starts with the offending field."""

    def __init__(self, field_name: str, reason: str):
        self.field = field_name
        super().__init__(f"{field_name}: {reason}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _show(value, limit=60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _float(v, where: str) -> float:
    try:
        return float(v)
    except OverflowError:  # a Python int beyond the float range
        raise TaskError(where, f"number {_show(v)} is too large") from None


def _number(value, where: str, positive=False, nonnegative=False, maximum=None, below=None) -> float:
    """A finite number; `positive`: > 0, `nonnegative`: >= 0, `maximum`: <= it, `below`: < it."""
    if not _is_number(value):
        raise TaskError(where, f"expected a number, got {_show(value)}")
    v = _float(value, where)
    if not math.isfinite(v):
        raise TaskError(where, f"must be finite, got {_show(value)}")
    if positive and v <= 0:
        raise TaskError(where, f"must be positive, got {_show(value)}")
    if nonnegative and v < 0:
        raise TaskError(where, f"must be >= 0, got {_show(value)}")
    if maximum is not None and v > maximum:
        raise TaskError(where, f"must be at most {maximum:g}, got {_show(value)}")
    if below is not None and v >= below:
        raise TaskError(where, f"must be below {below:g}, got {_show(value)}")
    return v


def _numbers(value, n: int | None, where: str) -> np.ndarray:
    """A list of `n` finite numbers (a tuple or a 1-D array from the Python API too)."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise TaskError(where, f"expected a list of {n or ''} numbers, got {_show(value)}".replace("  ", " "))
    if n is not None and len(value) != n:
        raise TaskError(where, f"expected {n} numbers, got {len(value)}")
    out = np.empty(len(value))
    for i, v in enumerate(value):
        if not _is_number(v):
            raise TaskError(where, f"expected numbers, got {_show(v)} at [{i}] in {_show(value)}")
        out[i] = _float(v, where)
    if not np.all(np.isfinite(out)):
        raise TaskError(where, f"numbers must be finite, got {_show(value)}")
    return out


def _whole(value, where: str, lo: int, hi: int) -> int:
    """A whole number (an integer; 3.0 is accepted as 3) in [lo, hi]."""
    if isinstance(value, (float, np.floating)) and math.isfinite(value) and value == int(value):
        value = int(value)
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise TaskError(where, f"expected a whole number, got {_show(value)}")
    if not lo <= value <= hi:
        raise TaskError(where, f"must be a whole number in {lo}..{hi}, got {_show(value)}")
    return int(value)


def _unit(v, where: str) -> np.ndarray:
    """The unit vector along v, scaled by its largest entry first so that [1e200, 0, 0] gives [1, 0, 0] rather than
    overflowing to the zero vector. A vector already of unit length is kept bit for bit (files round-trip)."""
    v = np.array(v, dtype=float)
    if not np.all(np.isfinite(v)):
        raise TaskError(where, f"numbers must be finite, got {v.tolist()}")
    scale = float(np.max(np.abs(v))) if v.size else 0.0
    if scale == 0.0:
        raise TaskError(where, "zero vector has no direction")
    w = v / scale
    nw = float(np.linalg.norm(w))
    if abs(scale * nw - 1.0) <= 1e-12:  # Python floats: a huge product is inf, without numpy's overflow warning
        return v
    return w / nw


def _list_length(d: dict, key: str, where: str) -> int:
    value = d.get(key) if isinstance(d, dict) else None
    return len(value) if isinstance(value, list) else 0


def check_sizes(d: dict) -> None:
    """Counts that bound memory and time, checked before anything is built from a raw task mapping."""
    n = _list_length(d, "targets", "targets")
    if n > MAX_TARGETS:
        raise TaskError("targets", f"{n} targets, more than the maximum of {MAX_TARGETS}")
    obstacles = d.get("obstacles") if isinstance(d.get("obstacles"), dict) else {}
    grid = obstacles.get("grid") if isinstance(obstacles.get("grid"), dict) else {}
    n = _list_length(grid, "occupied", "obstacles.grid.occupied")
    if n > MAX_VOXELS:
        raise TaskError("obstacles.grid.occupied", f"{n} entries, more than the maximum of {MAX_VOXELS}")
    n = sum(_list_length(obstacles, k, "obstacles") for k in ("boxes", "spheres", "cylinders"))
    if n > MAX_OBSTACLES:
        raise TaskError("obstacles", f"{n} boxes, spheres and cylinders, more than the maximum of {MAX_OBSTACLES}")


def grid_shape(raw, where="obstacles.grid.shape") -> tuple[int, int, int]:
    if not isinstance(raw, (list, tuple)) or len(raw) != 3:
        raise TaskError(where, f"expected three positive whole numbers, got {_show(raw)}")
    shape = tuple(_whole(s, where, 1, MAX_VOXELS) for s in raw)
    if math.prod(shape) > MAX_VOXELS:
        raise TaskError(where, f"{list(shape)} is {math.prod(shape):,} voxels, more than the maximum of "
                               f"{MAX_VOXELS:,}")
    return shape


def restarts_value(raw) -> int:
    return _whole(raw, "restarts", 1, MAX_RESTARTS)


def _first_out(values: np.ndarray, limit: float):
    """Index of the first row of values with an entry beyond +-limit, or None."""
    bad = np.flatnonzero(np.any(np.abs(values.reshape(len(values), -1)) > limit, axis=1)) if len(values) else []
    return int(bad[0]) if len(bad) else None


def _within(where: str, values, limit: float, what: str) -> None:
    values = np.asarray(values, dtype=float)
    k = _first_out(values, limit)
    if k is not None:
        raise TaskError(where.format(k), f"{what} must lie within +-{limit:g} m, got {values[k].tolist()}")


def check_bounds(task) -> None:
    """The physical bounds of the table above, on a built task."""
    if not isinstance(task.name, str) or len(task.name) > MAX_NAME:
        raise TaskError("name", f"expected a string of at most {MAX_NAME} characters, got {_show(task.name)}")
    if task.module_set is not None and (not isinstance(task.module_set, str) or not task.module_set.strip()):
        raise TaskError("module_set", f"expected a module set name or a catalogue path, got {_show(task.module_set)}")
    if len(task.targets) > MAX_TARGETS:
        raise TaskError("targets", f"{len(task.targets)} targets, more than the maximum of {MAX_TARGETS}")
    _within("targets[{}].position", [t.position for t in task.targets], MAX_POSITION, "positions")
    for key in ("boxes", "spheres", "cylinders"):
        shapes = getattr(task, key)
        _within(f"obstacles.{key}[{{}}].center", [o.center for o in shapes], MAX_POSITION, "centres")
        for k, o in enumerate(shapes):
            for name, value in zip(("size",) if key == "boxes" else ("radius", "length"),
                                   (o.size,) if key == "boxes" else o.dims):
                if np.any(np.asarray(value) > MAX_SIZE):
                    raise TaskError(f"obstacles.{key}[{k}].{name}", f"must be at most {MAX_SIZE:g} m, got "
                                                                    f"{np.asarray(value).tolist()}")
    base = task.base
    if base is not None:
        _within("base.position", [np.asarray(base)[:3, 3]], MAX_POSITION, "the base position")
    g = task.grid
    _number(g.voxel_size, "obstacles.grid.voxel_size", positive=True, maximum=MAX_VOXEL_SIZE)
    if g.voxel_size < MIN_VOXEL_SIZE:
        raise TaskError("obstacles.grid.voxel_size", f"must be at least {MIN_VOXEL_SIZE:g} m, got {g.voxel_size}")
    _within("obstacles.grid.origin", [g.origin], MAX_POSITION, "the grid")
    far = g.origin + np.asarray(g.shape) * g.voxel_size
    if np.any(np.abs(far) > MAX_POSITION):
        raise TaskError("obstacles.grid.shape", f"the grid's far corner {far.tolist()} lies beyond +-{MAX_POSITION:g} m")
    _number(task.eps_p, "tolerance.position", positive=True, maximum=MAX_TOLERANCE_POSITION)
    _number(task.eps_n, "tolerance.axis", positive=True, below=MAX_TOLERANCE_AXIS)
    _number(task.eps_r, "tolerance.orientation", positive=True, below=MAX_TOLERANCE_ORIENTATION)
    _number(task.w_joints, "weights.joints", nonnegative=True, maximum=MAX_WEIGHT)
    _number(task.w_mass, "weights.mass", nonnegative=True, maximum=MAX_WEIGHT)
    _number(task.payload, "payload", nonnegative=True, maximum=MAX_PAYLOAD)
    restarts_value(task.restarts)
    if len(task.targets) * task.restarts > MAX_SOLVES:
        raise TaskError("restarts", f"{len(task.targets)} targets x {task.restarts} restarts is more than "
                                    f"{MAX_SOLVES:,} IK problems per robot")


def base_point(task) -> np.ndarray:
    base = task.base
    return np.zeros(3) if base is None else np.asarray(base, dtype=float)[:3, 3]


def _encloses(shape, point, eps=1e-6) -> bool:
    """Whether the shape holds the point and every point within eps of it: inside, not only on the surface."""
    probes = point + np.vstack([np.zeros(3), eps * np.eye(3), -eps * np.eye(3)])
    return bool(np.all(shape.contains(probes)))


def check_placement(task) -> None:
    """No target inside an obstacle, no obstacle enclosing the base. Vectorised over targets: a task may have
    10,000 of them."""
    g = task.grid
    P = np.array([t.position for t in task.targets])
    if g.occupied:
        ijk = np.floor((P - g.origin) / g.voxel_size).astype(np.int64)
        occupied = np.zeros(g.shape, dtype=bool)
        occupied[tuple(np.array(g.occupied).T)] = True
        inside = np.all((ijk >= 0) & (ijk < np.array(g.shape)), axis=1)
        hit = np.zeros(len(P), dtype=bool)
        hit[inside] = occupied[tuple(ijk[inside].T)]
        if hit.any():
            i = int(np.flatnonzero(hit)[0])
            raise TaskError(f"targets[{i}].position", f"inside the occupied voxel {ijk[i].tolist()}")
    for key in ("boxes", "spheres", "cylinders"):
        for k, b in enumerate(getattr(task, key)):
            hit = np.atleast_1d(b.contains(P))
            if hit.any():
                raise TaskError(f"targets[{int(np.flatnonzero(hit)[0])}].position", f"inside obstacles.{key}[{k}]")
    base = base_point(task)
    v = g.voxel_of(base)  # the only voxel that can hold the base inside it
    if v is not None and v in set(g.occupied) and _encloses(g.voxel_box(v), base):
        raise TaskError("obstacles.grid.occupied", f"the voxel {list(v)} encloses the robot's base at "
                                                   f"{base.tolist()}")
    for key in ("boxes", "spheres", "cylinders"):
        for k, b in enumerate(getattr(task, key)):
            if _encloses(b, base):
                raise TaskError(f"obstacles.{key}[{k}]", f"encloses the robot's base at {base.tolist()}")
