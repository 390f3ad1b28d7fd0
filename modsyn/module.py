"""Modules: the hardware parts a catalogue offers, as immutable values.

Every module has an input frame and an output frame. The output frame of module k is the input frame of module k+1.
An actuator's output frame is its fixed transform followed by a revolute joint about the output z axis: the joint
rotates everything distal to it. All geometric and inertial quantities of a module are expressed in its input frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

KINDS = ("base", "actuator", "link", "bracket", "end_effector")
MODULE_KEYS = {"name", "kind", "inputs", "output", "transform", "mass", "com", "inertia", "joint", "shapes",
               "description"}

# Physical bounds of catalogue data: beyond them a value is a typo or an overflow, not hardware.
MAX_LENGTH = 100.0       # m: offsets, centres of mass, shape dimensions
MAX_ANGLE = 4 * math.pi  # rad: rpy angles and joint limits (two turns either way)
MAX_MASS = 1000.0        # kg per module
MAX_INERTIA = 1.0e4      # kg m^2
MAX_TORQUE = 1.0e5       # Nm
MAX_VELOCITY = 1.0e4     # rad/s


class FieldError(ValueError):
    """Malformed catalogue data: `field` is the offending field (relative to the value being read), `problem` why."""

    def __init__(self, field_name: str, problem: str):
        self.field, self.problem = field_name, problem
        super().__init__(f"{field_name}: {problem}" if field_name else problem)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _join(where: str, key) -> str:
    return f"{where}.{key}" if where else str(key)


def mapping(d, where: str, known: set[str]) -> dict:
    if not isinstance(d, dict):
        raise FieldError(where, f"expected a mapping, got {_show(d)}")
    unknown = sorted(str(k) for k in set(d) - known)
    if unknown:
        raise FieldError(_join(where, unknown[0]), f"unknown key (known: {', '.join(sorted(known))})")
    return d


def required(d: dict, key: str, where: str):
    if key not in d:
        raise FieldError(_join(where, key), "required")
    return d[key]


def number(value, where: str, lo: float = -math.inf, hi: float = math.inf, positive: bool = False) -> float:
    """A JSON number (not a bool, not a string), finite, within [lo, hi] (and > 0 where `positive`)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FieldError(where, f"expected a number, got {_show(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise FieldError(where, f"number too large: {_show(value)}") from None
    if not math.isfinite(x):
        raise FieldError(where, f"must be finite, got {x}")
    if not lo <= x <= hi or (positive and not x > 0):
        raise FieldError(where, f"must be {'> 0 and ' if positive else ''}within [{lo:g}, {hi:g}], got {x:g}")
    return x


def vector(value, n: int, where: str, lo: float, hi: float, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise FieldError(where, f"expected a list of {n} numbers, got {_show(value)}")
    return tuple(number(v, f"{where}[{k}]", lo, hi, positive) for k, v in enumerate(value))


def connector(value, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise FieldError(where, f"a connector type is a non-empty string, got {_show(value)}")
    return value


def rpy_matrix(rpy) -> np.ndarray:
    """Rotation of URDF roll-pitch-yaw angles: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of `rpy_matrix` (pitch in [-pi/2, pi/2])."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-10:
        return (math.atan2(-R[1, 2], R[1, 1]), pitch, 0.0)
    return (math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0]))


def homogeneous(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def _vector(value, n: int, what: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{what}: expected {n} numbers, got {np.asarray(value).size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: numbers must be finite")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class Origin:
    """A pose in the module's input frame (URDF convention: translation xyz, then rotation rpy)."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "xyz", _vector(self.xyz, 3, "origin.xyz"))
        object.__setattr__(self, "rpy", _vector(self.rpy, 3, "origin.rpy"))

    @property
    def matrix(self) -> np.ndarray:
        return homogeneous(self.xyz, self.rpy)

    @classmethod
    def from_dict(cls, d, where: str) -> "Origin":
        d = mapping(d, where, {"xyz", "rpy"})
        return cls(vector(d.get("xyz", [0.0] * 3), 3, _join(where, "xyz"), -MAX_LENGTH, MAX_LENGTH),
                   vector(d.get("rpy", [0.0] * 3), 3, _join(where, "rpy"), -MAX_ANGLE, MAX_ANGLE))

    def to_dict(self) -> dict:
        return {"xyz": list(self.xyz), "rpy": list(self.rpy)}


@dataclass(frozen=True)
class Shape:
    """A collision body: `box` (size x, y, z), `cylinder` and `capsule` (radius, length, along z), `sphere`, or `mesh`
    (a mesh `file`, an absolute path, its vertices multiplied by `scale`). A mesh's `dims` are the extents of its
    bounding box, computed from the file (through coal), so that code needing only a size can use `bounding_box`."""

    type: str
    dims: tuple[float, ...] = ()
    origin: Origin = Origin()
    file: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    DIMS = {"box": ("size", 3), "cylinder": ("radius length", 2), "capsule": ("radius length", 2), "sphere": ("radius", 1),
            "mesh": ("file", 3)}

    def __post_init__(self):
        if self.type not in self.DIMS:
            raise ValueError(f"shape type {self.type!r}: expected one of {', '.join(self.DIMS)}")
        if self.type == "mesh":
            self._mesh_post_init()
            return
        if self.file is not None:
            raise ValueError(f"a {self.type} has no file")
        dims = _vector(self.dims, self.DIMS[self.type][1], f"{self.type} dimensions")
        if min(dims) <= 0:
            raise ValueError(f"{self.type} dimensions must be positive, got {dims}")
        object.__setattr__(self, "dims", dims)

    def _mesh_post_init(self):
        from .mesh import mesh_bounds
        if not isinstance(self.file, str) or not self.file:
            raise ValueError("a mesh needs a file")
        path = Path(self.file)
        if not path.is_absolute():
            raise ValueError(f"mesh file {self.file}: expected an absolute path (catalogues resolve relative ones)")
        scale = _vector(self.scale, 3, "mesh scale")
        if min(scale) <= 0:
            raise ValueError(f"mesh scale must be positive, got {scale}")
        lo, hi = mesh_bounds(path, scale)
        dims = tuple(float(v) for v in hi - lo)
        if min(dims) <= 0:
            raise ValueError(f"mesh file {self.file}: flat (bounding box {list(dims)})")
        # the bounding box's centre in the mesh frame (not a field: it follows from the file)
        centre = np.eye(4)
        centre[:3, 3] = (lo + hi) / 2
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "dims", dims)
        object.__setattr__(self, "_centre", centre)

    @property
    def centre(self) -> np.ndarray:
        """The pose of the bounding box's centre in the shape's frame (identity but for a mesh)."""
        return self.__dict__.get("_centre", np.eye(4)).copy()

    @property
    def half_extents(self) -> np.ndarray:
        """Half the sizes of the shape's own box (in its frame: a cylinder's and a capsule's axis is z); a mesh's,
        of its bounding box around `centre`."""
        d = np.asarray(self.dims, dtype=float)
        if self.type in ("box", "mesh"):
            return d / 2
        if self.type == "sphere":
            return np.full(3, d[0])
        return np.array([d[0], d[0], d[1] / 2 + (d[0] if self.type == "capsule" else 0.0)])

    @property
    def bounding_box(self) -> "Shape":
        """This shape where only a size is needed: a mesh becomes the box around it (same parent frame), others
        stay as they are."""
        if self.type != "mesh":
            return self
        return Shape("box", self.dims, _origin_of(self.origin.matrix @ self.centre))

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"type": self.type}
        if self.type == "box":
            d["size"] = list(self.dims)
        elif self.type == "sphere":
            d["radius"] = self.dims[0]
        elif self.type == "mesh":
            d["file"], d["scale"] = self.file, list(self.scale)
        else:
            d["radius"], d["length"] = self.dims
        d["origin"] = self.origin.to_dict()
        return d

    @classmethod
    def from_dict(cls, d, where: str = "shape", base_dir: str | Path | None = None) -> "Shape":
        """A relative mesh `file` is relative to `base_dir` (the catalogue file's folder; the working directory
        without one)."""
        d = mapping(d, where, {"type", "size", "radius", "length", "origin", "file", "scale"})
        t = d.get("type")
        if not isinstance(t, str) or t not in cls.DIMS:
            raise FieldError(f"{where}.type", f"expected one of {', '.join(cls.DIMS)}, got {_show(t)}")
        keys = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length"),
                "capsule": ("radius", "length"), "mesh": ("file", "scale")}[t]
        extra = set(d) - set(keys) - {"type", "origin"}
        if extra:
            raise FieldError(f"{where}.{sorted(extra)[0]}", f"not a dimension of a {t}")
        origin = Origin.from_dict(d.get("origin", {}), f"{where}.origin")
        if t == "mesh":
            f = required(d, "file", where)
            if not isinstance(f, str) or not f.strip():
                raise FieldError(f"{where}.file", f"a mesh file path, got {_show(f)}")
            scale = d.get("scale", [1.0, 1.0, 1.0])
            scale = vector([scale] * 3 if isinstance(scale, (int, float)) and not isinstance(scale, bool) else scale,
                           3, f"{where}.scale", 0.0, MAX_LENGTH, positive=True)
            path = Path(f).expanduser()
            if not path.is_absolute():
                path = Path(base_dir or ".") / path
            try:
                return cls("mesh", (), origin, str(path.resolve()), scale)
            except ValueError as e:
                raise FieldError(f"{where}.file", str(e)) from None
        if t == "box":
            dims = vector(required(d, "size", where), 3, f"{where}.size", 0.0, MAX_LENGTH, positive=True)
        else:
            dims = tuple(number(required(d, k, where), f"{where}.{k}", 0.0, MAX_LENGTH, positive=True) for k in keys)
        return cls(t, dims, origin)


def _origin_of(T: np.ndarray) -> Origin:
    return Origin(tuple(T[:3, 3]), matrix_rpy(T[:3, :3]))


@dataclass(frozen=True)
class Joint:
    """A revolute joint about the actuator's output z axis."""

    lower: float = -math.pi
    upper: float = math.pi
    peak_torque: float = math.inf  # Nm
    max_velocity: float = math.inf  # rad/s

    def __post_init__(self):
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)) or self.lower > self.upper:
            raise ValueError(f"joint limits must be finite with lower <= upper, got [{self.lower}, {self.upper}]")
        if not self.peak_torque > 0:
            raise ValueError(f"joint peak_torque must be positive, got {self.peak_torque}")

    @classmethod
    def from_dict(cls, d, where: str) -> "Joint":
        """Limits default to [-pi, pi]; a missing peak_torque or max_velocity means none is declared (unlimited)."""
        d = mapping(d, where, {"lower", "upper", "peak_torque", "max_velocity"})
        lower = number(d.get("lower", -math.pi), _join(where, "lower"), -MAX_ANGLE, MAX_ANGLE)
        upper = number(d.get("upper", math.pi), _join(where, "upper"), -MAX_ANGLE, MAX_ANGLE)
        if lower > upper:
            raise FieldError(_join(where, "upper"), f"must be >= lower ({lower:g}), got {upper:g}")
        torque = d.get("peak_torque")
        velocity = d.get("max_velocity")
        return cls(lower, upper,
                   math.inf if torque is None else number(torque, _join(where, "peak_torque"), 0, MAX_TORQUE, True),
                   math.inf if velocity is None else number(velocity, _join(where, "max_velocity"), 0, MAX_VELOCITY,
                                                            True))

    def to_dict(self) -> dict:
        # an undeclared (infinite) limit is left out: JSON has no infinity
        d = {"lower": self.lower, "upper": self.upper}
        if math.isfinite(self.peak_torque):
            d["peak_torque"] = self.peak_torque
        if math.isfinite(self.max_velocity):
            d["max_velocity"] = self.max_velocity
        return d


@dataclass(frozen=True)
class Module:
    """One catalogue entry.

    `inputs` lists the connector types this module's input accepts; `output` is the connector type of its output
    (None for an end-effector). `transform` is the fixed pose of the output frame in the input frame; for an
    actuator the joint rotation about the output z axis follows it. `inertia` is [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] about
    the centre of mass, in input-frame axes.
    """

    name: str
    kind: str
    inputs: tuple[str, ...]
    output: str | None
    transform: Origin = Origin()
    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    joint: Joint | None = None
    shapes: tuple[Shape, ...] = ()
    description: str = ""

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str) or any(c.isspace() for c in self.name) or ">" in self.name:
            raise ValueError(f"module name {self.name!r}: a non-empty word without spaces or '>'")
        if self.kind not in KINDS:
            raise ValueError(f"module {self.name}: kind {self.kind!r} is not one of {', '.join(KINDS)}")
        object.__setattr__(self, "inputs", tuple(self.inputs))
        if (self.kind == "actuator") != (self.joint is not None):
            raise ValueError(f"module {self.name}: an actuator needs a joint and only an actuator has one")
        if self.kind == "base" and self.inputs:
            raise ValueError(f"module {self.name}: a base has no input connector")
        if self.kind != "base" and not self.inputs:
            raise ValueError(f"module {self.name}: needs at least one input connector type")
        if (self.kind == "end_effector") != (self.output is None):
            raise ValueError(f"module {self.name}: an end-effector has no output connector and only it")
        if not (math.isfinite(self.mass) and self.mass >= 0):
            raise ValueError(f"module {self.name}: mass must be finite and >= 0, got {self.mass}")
        object.__setattr__(self, "com", _vector(self.com, 3, f"module {self.name}: com"))
        object.__setattr__(self, "inertia", _vector(self.inertia, 6, f"module {self.name}: inertia"))
        object.__setattr__(self, "shapes", tuple(self.shapes))

    @property
    def n_joints(self) -> int:
        return 1 if self.joint is not None else 0

    @property
    def inertia_matrix(self) -> np.ndarray:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    def accepts(self, previous: "Module") -> bool:
        return previous.output is not None and previous.output in self.inputs

    def to_dict(self) -> dict:
        d: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind,
            "inputs": list(self.inputs),
            "output": self.output,
            "transform": self.transform.to_dict(),
            "mass": self.mass,
            "com": list(self.com),
            "inertia": list(self.inertia),
        }
        if self.joint is not None:
            d["joint"] = self.joint.to_dict()
        d["shapes"] = [s.to_dict() for s in self.shapes]
        if self.description:
            d["description"] = self.description
        return d

    @classmethod
    def from_dict(cls, d, base_dir: str | Path | None = None) -> "Module":
        """A module from catalogue data, strictly: required fields required, numbers JSON numbers within the bounds
        above. Errors are `FieldError`s whose field is relative to the module (e.g. `joint.lower`)."""
        d = mapping(d, "", MODULE_KEYS)
        name = required(d, "name", "")
        if not isinstance(name, str) or not name or any(c.isspace() for c in name) or ">" in name:
            raise FieldError("name", f"a non-empty word without spaces or '>', got {_show(name)}")
        kind = required(d, "kind", "")
        if kind not in KINDS:
            raise FieldError("kind", f"expected one of {', '.join(KINDS)}, got {_show(kind)}")
        if kind == "base":
            inputs = d.get("inputs", [])
            if inputs != []:
                raise FieldError("inputs", "a base has no input connector (leave it out or give [])")
        else:
            inputs = required(d, "inputs", "")
            if not isinstance(inputs, list) or not inputs:
                raise FieldError("inputs", f"a non-empty list of connector types, got {_show(inputs)}")
            for k, t in enumerate(inputs):
                connector(t, f"inputs[{k}]")
            if len(set(inputs)) != len(inputs):
                raise FieldError("inputs", f"a connector type is listed twice: {inputs}")
        if kind == "end_effector":
            output = d.get("output")
            if output is not None:
                raise FieldError("output", "an end-effector has no output connector (leave it out or give null)")
        else:
            output = connector(required(d, "output", ""), "output")
        joint = None
        if kind == "actuator":
            joint = Joint.from_dict(required(d, "joint", ""), "joint")
        elif "joint" in d:
            raise FieldError("joint", f"only an actuator has a joint, this is a {kind}")
        shapes = d.get("shapes", [])
        if not isinstance(shapes, list):
            raise FieldError("shapes", f"expected a list of shapes, got {_show(shapes)}")
        description = d.get("description", "")
        if not isinstance(description, str):
            raise FieldError("description", f"expected a string, got {_show(description)}")
        inertia = vector(d.get("inertia", [0.0] * 6), 6, "inertia", -MAX_INERTIA, MAX_INERTIA)
        if min(inertia[:3]) < 0:
            raise FieldError("inertia", f"the moments Ixx, Iyy, Izz must be >= 0, got {list(inertia[:3])}")
        return cls(
            name=name, kind=kind, inputs=tuple(inputs), output=output,
            transform=Origin.from_dict(d.get("transform", {}), "transform"),
            mass=number(required(d, "mass", ""), "mass", 0.0, MAX_MASS),
            com=vector(d.get("com", [0.0] * 3), 3, "com", -MAX_LENGTH, MAX_LENGTH),
            inertia=inertia, joint=joint,
            shapes=tuple(Shape.from_dict(sh, f"shapes[{k}]", base_dir) for k, sh in enumerate(shapes)),
            description=description,
        )
