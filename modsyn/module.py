"""Modules: the hardware parts a catalogue offers, as immutable values.

Every module has an input frame and an output frame. The output frame of module k is the input frame of module k+1.
An actuator's output frame is its fixed transform followed by a revolute joint about the output z axis: the joint
rotates everything distal to it. All geometric and inertial quantities of a module are expressed in its input frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

KINDS = ("base", "actuator", "link", "bracket", "end_effector")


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

    def to_dict(self) -> dict:
        return {"xyz": list(self.xyz), "rpy": list(self.rpy)}


@dataclass(frozen=True)
class Shape:
    """A collision primitive: `box` (size x, y, z), `cylinder` and `capsule` (radius, length, along z), `sphere`."""

    type: str
    dims: tuple[float, ...]
    origin: Origin = Origin()

    DIMS = {"box": ("size", 3), "cylinder": ("radius length", 2), "capsule": ("radius length", 2), "sphere": ("radius", 1)}

    def __post_init__(self):
        if self.type not in self.DIMS:
            raise ValueError(f"shape type {self.type!r}: expected one of {', '.join(self.DIMS)}")
        dims = _vector(self.dims, self.DIMS[self.type][1], f"{self.type} dimensions")
        if min(dims) <= 0:
            raise ValueError(f"{self.type} dimensions must be positive, got {dims}")
        object.__setattr__(self, "dims", dims)

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"type": self.type}
        if self.type == "box":
            d["size"] = list(self.dims)
        elif self.type == "sphere":
            d["radius"] = self.dims[0]
        else:
            d["radius"], d["length"] = self.dims
        d["origin"] = self.origin.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Shape":
        t = d.get("type")
        if t == "box":
            dims = d["size"]
        elif t == "sphere":
            dims = [d["radius"]]
        elif t in ("cylinder", "capsule"):
            dims = [d["radius"], d["length"]]
        else:
            raise ValueError(f"shape type {t!r}: expected one of box, cylinder, capsule, sphere")
        o = d.get("origin", {})
        return cls(t, tuple(dims), Origin(o.get("xyz", (0, 0, 0)), o.get("rpy", (0, 0, 0))))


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
            j = self.joint
            d["joint"] = {"lower": j.lower, "upper": j.upper, "peak_torque": j.peak_torque,
                          "max_velocity": j.max_velocity}
        d["shapes"] = [s.to_dict() for s in self.shapes]
        if self.description:
            d["description"] = self.description
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Module":
        known = {"name", "kind", "inputs", "output", "transform", "mass", "com", "inertia", "joint", "shapes",
                 "description"}
        name = d.get("name", "?")
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"module {name}: unknown key(s) {', '.join(sorted(unknown))}")
        for key in ("name", "kind"):
            if key not in d:
                raise ValueError(f"module {name}: missing key {key!r}")
        t = d.get("transform", {})
        j = d.get("joint")
        joint = None
        if j is not None:
            joint = Joint(float(j.get("lower", -math.pi)), float(j.get("upper", math.pi)),
                          float(j.get("peak_torque", math.inf)), float(j.get("max_velocity", math.inf)))
        return cls(
            name=d["name"], kind=d["kind"], inputs=tuple(d.get("inputs", ())), output=d.get("output"),
            transform=Origin(t.get("xyz", (0, 0, 0)), t.get("rpy", (0, 0, 0))),
            mass=float(d.get("mass", 0.0)), com=tuple(d.get("com", (0, 0, 0))),
            inertia=tuple(d.get("inertia", (0,) * 6)), joint=joint,
            shapes=tuple(Shape.from_dict(s) for s in d.get("shapes", ())),
            description=d.get("description", ""),
        )
