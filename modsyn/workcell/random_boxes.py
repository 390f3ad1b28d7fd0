"""The `random-boxes` family: boxes (some turned, some thin), spheres and cylinders, mostly near the targets.
"""
from __future__ import annotations

import math

import numpy as np

from ..obstacles import Cylinder, Sphere
from ..rotations import rotation_about
from ..task import Box
from .arm import Arm
from .layout import Params, place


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


def build(rng, arm: Arm, n, par: Params, keepout):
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
            if place(arm, chosen, keepout, obstacles, [], [_random_shape(rng, c, thin, rounded)]):
                break
    par.note("placed", len(obstacles))
    return obstacles, chosen
