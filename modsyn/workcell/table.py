"""The `table` family: a table top on legs with objects on it; top-down grasps just above the objects.
"""
from __future__ import annotations

import math

import numpy as np

from .arm import Arm, near_base
from .layout import Frame, Params, cone_cos, floor, place


def build(rng, arm: Arm, n, par: Params, keepout):
    f = Frame(par)
    z_floor, obstacles = floor(par)
    depth, width, thick = par.u("depth", 0.4, 0.6), par.u("width", 0.7, 1.1), par.u("thickness", 0.02, 0.04)
    cone = cone_cos(par, 20.0)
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
    if front < 0.25 or near_base(obstacles, keepout):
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
            place(arm, chosen, keepout, obstacles, objects, on_table(arm.p[i] @ f.d, arm.p[i] @ f.l, h))
    for _ in range(int(par("clutter", lambda: int(rng.integers(0, 4))))):  # objects nobody picks
        x, y = front + rng.uniform(0.05, depth - 0.05), centre + rng.uniform(-1, 1) * (width / 2 - 0.05)
        place(arm, chosen, keepout, obstacles, objects, on_table(x, y, rng.uniform(0.03, 0.15), 6))
    par.note("objects", len(objects))
    return obstacles, chosen
