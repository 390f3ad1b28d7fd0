"""The `shelf` family: boards between side walls with a back, open towards the robot; targets in the bays, pointing in.
"""
from __future__ import annotations

import math

import numpy as np

from .arm import Arm, near_base
from .layout import Frame, Params, cone_cos, floor


def build(rng, arm: Arm, n, par: Params, keepout):
    f = Frame(par)
    z_floor, obstacles = floor(par)
    boards = int(par("boards", lambda: int(rng.integers(2, 5))))
    depth, width, t = par.u("depth", 0.25, 0.35), par.u("width", 0.6, 1.0), 0.02
    gaps = [float(g) for g in par("gaps", lambda: [float(g) for g in rng.uniform(0.22, 0.38, boards - 1)])]
    cone = cone_cos(par, 25.0)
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
    return None if near_base(obstacles, keepout) else (obstacles, arm.pick(rng, want, obstacles, n))
