"""Laying a scene out: its parameters (given or drawn, all recorded), its frame (heading, lateral, up), the floor, and
placing an obstacle only where it spoils no chosen target."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..task import Box
from .arm import Arm

Z = np.array([0.0, 0.0, 1.0])


class Params:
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


class Frame:
    """The scene's frame: heading d (towards the scene, `yaw` degrees about z from x), lateral l, up z."""

    def __init__(self, par: Params):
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


def floor(par: Params) -> tuple[float, list[Box]]:
    if not par("floor", lambda: True):
        return -math.inf, []
    z = par.u("floor_height", -0.6, -0.45)
    return z, [Box((0.0, 0.0, z - 0.01), (1.25, 1.25, 0.02))]


def cone_cos(par: Params, default: float) -> float:
    return math.cos(math.radians(float(par("cone", lambda: default))))


def overlaps(a, b) -> bool:
    (lo_a, hi_a), (lo_b, hi_b) = a.aabb(), b.aabb()
    return bool(np.all(lo_a < hi_b) and np.all(lo_b < hi_a))


def place(arm: Arm, chosen, keepout, obstacles, apart, candidates):
    """The first candidate that spoils no target and overlaps none of `apart`, appended to both lists."""
    for o in candidates:
        if not any(overlaps(o, f) for f in apart) and arm.admits(o, chosen, keepout):
            obstacles.append(o)
            apart.append(o)
            return o
    return None
