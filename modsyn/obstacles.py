"""Obstacle shapes of a task beside the voxel grid: boxes (in `modsyn.task`), spheres and cylinders.

Every obstacle is a value with `kind` ("box", "sphere", "cylinder"), `center` (3), `rotation` (3x3, the shape's
axes in the world; a cylinder's axis is its z), `dims` (box: x, y, z sizes; sphere: radius; cylinder: radius,
length), `size` (extents of its own bounding box along its axes), `placement` (4x4), `coal()` (the coal collision
geometry, centred in its frame) and `contains(points)`. Collision checks, the IK-time collision residual, pictures
and occupancy encodings read only this interface.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rotations import rotation_about, transform


class Obstacle:
    kind = ""

    @property
    def rotation(self) -> np.ndarray:
        return np.eye(3)

    @property
    def placement(self) -> np.ndarray:
        return transform(self.rotation, self.center)

    def local(self, points) -> np.ndarray:
        """Points (N x 3 or 3) in the shape's own frame."""
        return (np.asarray(points, dtype=float) - self.center) @ self.rotation

    def corners(self) -> np.ndarray:
        """The 8 corners of the shape's own bounding box, in the world (8 x 3)."""
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        return self.center + (signs * self.size / 2) @ self.rotation.T

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World-axis-aligned bounds (lo, hi) of the shape's own bounding box."""
        c = self.corners()
        return c.min(axis=0), c.max(axis=0)

    def coal(self):
        raise NotImplementedError

    def contains(self, points):
        """Whether each point (or the one point) lies inside or on the shape."""
        raise NotImplementedError


def _frozen(obj, name, value):
    arr = np.array(value, dtype=float)
    arr.setflags(write=False)
    object.__setattr__(obj, name, arr)


@dataclass(frozen=True, eq=False)
class Sphere(Obstacle):
    center: np.ndarray
    radius: float
    kind = "sphere"

    def __post_init__(self):
        _frozen(self, "center", self.center)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def dims(self) -> tuple[float, ...]:
        return (self.radius,)

    @property
    def size(self) -> np.ndarray:
        return np.full(3, 2 * self.radius)

    def coal(self):
        import coal  # only where collisions are checked: task files load without it
        return coal.Sphere(self.radius)

    def contains(self, points):
        inside = np.linalg.norm(np.asarray(points, dtype=float) - self.center, axis=-1) <= self.radius
        return bool(inside) if np.ndim(inside) == 0 else inside

    def to_dict(self) -> dict:
        return {"center": [float(x) for x in self.center], "radius": self.radius}


@dataclass(frozen=True, eq=False)
class Cylinder(Obstacle):
    center: np.ndarray
    radius: float
    length: float
    axis: np.ndarray = (0.0, 0.0, 1.0)  # unit; the cylinder spans center +- length/2 along it
    kind = "cylinder"

    def __post_init__(self):
        _frozen(self, "center", self.center)
        a = np.array(self.axis, dtype=float)
        if abs(np.linalg.norm(a) - 1.0) > 1e-12:
            a = a / np.linalg.norm(a)
        _frozen(self, "axis", a)
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "length", float(self.length))
        R = rotation_about(a)
        R.setflags(write=False)
        object.__setattr__(self, "_rotation", R)

    @property
    def rotation(self) -> np.ndarray:
        return self._rotation

    @property
    def dims(self) -> tuple[float, ...]:
        return (self.radius, self.length)

    @property
    def size(self) -> np.ndarray:
        return np.array([2 * self.radius, 2 * self.radius, self.length])

    def coal(self):
        import coal
        return coal.Cylinder(self.radius, self.length)

    def contains(self, points):
        d = np.asarray(points, dtype=float) - self.center
        along = d @ self.axis
        radial = np.linalg.norm(d - along[..., None] * self.axis, axis=-1)
        inside = (np.abs(along) <= self.length / 2) & (radial <= self.radius)
        return bool(inside) if np.ndim(inside) == 0 else inside

    def to_dict(self) -> dict:
        return {"center": [float(x) for x in self.center], "radius": self.radius, "length": self.length,
                "axis": [float(x) for x in self.axis]}
