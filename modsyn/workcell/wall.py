"""The `wall` family: a thin wall to reach over, or a floor-to-ceiling pillar to reach around.
"""
from __future__ import annotations

import math

import numpy as np

from ..obstacles import Cylinder
from .arm import Arm, near_base
from .layout import Frame, Params, Z, floor


def build(rng, arm: Arm, n, par: Params, keepout):
    f = Frame(par)
    z_floor, obstacles = floor(par)
    ground = z_floor if math.isfinite(z_floor) else -0.625
    kind = str(par("kind", lambda: str(rng.choice(["wall", "pillar"]))))
    pos, centre = par.u("distance", 0.3, 0.55), par.u("offset", -0.2, 0.2)
    if kind == "wall":
        th, w, top = par.u("thickness", 0.02, 0.06), par.u("width", 0.5, 1.2), par.u("height", -0.1, 0.4)
        obstacles.append(f.box(pos, centre, (ground + top) / 2, th, w, top - ground))
        sides = [lambda al, la, zz: (al >= pos + th / 2 + 0.05) & (al <= pos + 0.45) & (np.abs(la - centre) <= w / 2)
                 & (zz <= top - 0.03),  # behind the wall, below its top
                 lambda al, la, zz: (al <= pos - th / 2 - 0.05) & (al >= 0.15) & (np.abs(la - centre) <= w / 2 + 0.2)]
    elif kind == "pillar":
        r = par.u("radius", 0.04, 0.1)
        obstacles.append(Cylinder(pos * f.d + centre * f.l + (ground + 0.625) / 2 * Z, r, 0.625 - ground, Z))
        sides = [lambda al, la, zz, k=k: (al >= pos - 0.1) & (al <= pos + 0.3) & (k * (la - centre) >= r + 0.05)
                 & (k * (la - centre) <= 0.5) for k in (-1, 1)]  # beside the pillar, on either side
    else:
        raise ValueError(f"workcell parameter kind: wall or pillar, got {kind!r}")
    if near_base(obstacles, keepout):
        return None

    def on(which):
        return lambda p, nrm: (p[:, 2] >= ground + 0.05) & (np.linalg.norm(p, axis=1) <= 1.0) & \
            np.any([side(*f.coords(p)) for side in which], 0)
    chosen = arm.pick(rng, on(sides[:1]), obstacles, (n + 1) // 2)
    chosen += arm.pick(rng, on(sides[1:]), obstacles, n - len(chosen), chosen)
    return obstacles, chosen + arm.pick(rng, on(sides), obstacles, n - len(chosen), chosen)
