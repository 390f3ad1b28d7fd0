"""The `bins` family: open boxes of thin walls on a stand; targets inside the bins, pointing down.
"""
from __future__ import annotations

import math

import numpy as np

from .arm import Arm, near_base
from .layout import Frame, Params, cone_cos, floor


def build(rng, arm: Arm, n, par: Params, keepout):
    f = Frame(par)
    z_floor, obstacles = floor(par)
    count = int(par("bins", lambda: int(rng.integers(min(3, math.ceil(n / 5)), 4))))  # about 5 targets fit in a bin
    wall, cone = par.u("wall", 0.01, 0.02), cone_cos(par, 30.0)
    along, lat, z = f.coords(arm.p)
    region = (arm.n[:, 2] <= -cone) & (along >= 0.3) & (along <= 0.6) & (np.abs(lat) <= 0.45) & \
        (z >= z_floor + 0.3) & (z <= 0.2)
    bins, zb = [], None  # (along, lateral, size along, size lateral, height), all on one stand at height zb
    for _ in range(count * 20):
        idx = np.flatnonzero(region if zb is None else region & (z >= zb + wall + 0.03) & (z <= zb + 0.22))
        if len(bins) == count or not len(idx):
            break
        a = rng.choice(idx)
        sa, sl, h = rng.uniform(0.24, 0.38), rng.uniform(0.24, 0.38), rng.uniform(0.12, 0.25)
        base = zb if zb is not None else z[a] - rng.uniform(wall + 0.03, h - 0.03)
        ca = along[a] + rng.uniform(-1, 1) * (sa / 2 - wall - 0.04)
        cl = lat[a] + rng.uniform(-1, 1) * (sl / 2 - wall - 0.04)
        if base + wall + 0.03 <= z[a] <= base + h - 0.03 and ca - sa / 2 >= 0.25 and \
                all(abs(ca - b[0]) >= (sa + b[2]) / 2 + 0.03 or abs(cl - b[1]) >= (sl + b[3]) / 2 + 0.03 for b in bins):
            bins.append((float(ca), float(cl), float(sa), float(sl), float(h)))
            zb = base
    if not bins:
        return None
    par.note("stand", zb)
    par.note("placed", [list(b) for b in bins])
    for ca, cl, sa, sl, h in bins:
        obstacles.append(f.box(ca, cl, zb + wall / 2, sa, sl, wall))
        obstacles += [f.box(ca + s * (sa - wall) / 2, cl, zb + wall + h / 2, wall, sl, h) for s in (-1, 1)]
        obstacles += [f.box(ca, cl + s * (sl - wall) / 2, zb + wall + h / 2, sa - 2 * wall, wall, h) for s in (-1, 1)]
    lo_a, hi_a = min(b[0] - b[2] / 2 for b in bins) - 0.04, max(b[0] + b[2] / 2 for b in bins) + 0.04
    lo_l, hi_l = min(b[1] - b[3] / 2 for b in bins) - 0.04, max(b[1] + b[3] / 2 for b in bins) + 0.04
    obstacles.append(f.box((lo_a + hi_a) / 2, (lo_l + hi_l) / 2, zb - 0.015, hi_a - lo_a, hi_l - lo_l, 0.03))
    if math.isfinite(z_floor) and zb - 0.03 > z_floor + 0.02:
        obstacles += f.legs(lo_a, hi_a, lo_l, hi_l, z_floor, zb - 0.03)
    if near_base(obstacles, keepout):
        return None

    def in_bins(which):  # inside the bins `which`, below their rims, tool pointing down
        def want(p, nrm):
            al, la, zz = f.coords(p)
            return (nrm[:, 2] <= -cone) & (zz >= zb + wall + 0.02) & np.any(
                [(np.abs(al - ca) <= sa / 2 - wall - 0.03) & (np.abs(la - cl) <= sl / 2 - wall - 0.03)
                 & (zz <= zb + wall + h - 0.01) for ca, cl, sa, sl, h in which], 0)
        return want
    chosen = []
    for b in bins:  # a target in every bin first, then anywhere in the bins
        got = arm.pick(rng, in_bins([b]), obstacles, min(max(1, n // len(bins)), n - len(chosen)), chosen)
        if not got:
            return None
        chosen += got
    return obstacles, chosen + arm.pick(rng, in_bins(bins), obstacles, n - len(chosen), chosen)
