"""Synthetic catalogues: HEBI-part catalogues of any size, for scaling studies (`synthetic`), and random kits of
HEBI-like and unlike parts, for training and testing a heuristic on catalogues it never saw (`random_kit`).

`synthetic(n)` always holds the 16 fixed parts (3 base mounts, the six X-series actuators X5-1 ... X8-16, the six X5
brackets, a tool) and fills the other n - 16 types with X5 tube links: extensions evenly spaced from 0.10 to 0.50 m
(rounded to the millimetre), each straight and twisted by pi/2, straight first. Nothing is random, so the same n always
gives the same catalogue; the actuators' torque limits are checked (declared in its data, `checks: [torque]`, which
puts the torque evaluator in the default stack). The shipped `synthetic-30-torque` is written by
`python -m modsyn.synthetic 30 module_sets`.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import hebi
from .module import Joint, Module, Origin, Shape, matrix_rpy
from .moduleset import N_MAX, ModuleSet
from .rotations import quaternion_matrix

FIXED = 3 + len(hebi.ACTUATORS) + len(hebi.BRACKETS) + 1
SHORTEST, LONGEST = 0.10, 0.50


def link_grid(n_links: int) -> list[tuple[float, float]]:
    """(extension, twist) of n_links links: ceil(n/2) extensions, straight then twisted, the last twist dropped if odd."""
    if n_links < 1:
        return []
    n_ext = (n_links + 1) // 2
    if n_ext == 1:
        extensions = [SHORTEST]
    else:
        extensions = [round(SHORTEST + (LONGEST - SHORTEST) * k / (n_ext - 1), 3) for k in range(n_ext)]
    pairs = [(e, t) for e in extensions for t in (0.0, math.pi / 2)]
    return pairs[:n_links]


def synthetic(n_types: int = 30, n_max: int = 16) -> ModuleSet:
    if n_types <= FIXED:
        raise ValueError(f"a synthetic catalogue needs more than {FIXED} module types (its fixed parts) to have "
                         f"links; got {n_types}")
    modules = [
        hebi.base("base-up", (0, 0, 0), "mount, first joint axis +z"),
        hebi.base("base-side", (0, math.pi / 2, 0), "mount, first joint axis +x"),
        hebi.base("base-down", (math.pi, 0, 0), "mount, first joint axis -z"),
    ]
    modules += [hebi.actuator(t, t) for t in hebi.ACTUATORS]
    for e, t in link_grid(n_types - FIXED):
        modules.append(hebi.x5_link(f"link-{e:.3f}" + ("-twist" if t else ""), e, t))
    modules += [hebi.bracket(f"bracket-{b}", b) for b in hebi.BRACKETS]
    modules.append(hebi.tool())
    return ModuleSet(f"synthetic-{n_types}-torque", modules, n_max,
                     f"synthetic catalogue of {n_types} HEBI part types (modsyn.synthetic): 3 mounts, 6 actuators, "
                     f"{n_types - FIXED} X5 links 0.10-0.50 m, 6 brackets, a tool; torque limits checked",
                     checks=("torque",))


def write_catalogue(n_types: int, folder: Path) -> Path:
    path = Path(folder) / f"synthetic-{n_types}-torque.json"
    synthetic(n_types).save(path)
    return path


# -- random kits ---------------------------------------------------------------------------------------------------
# Parts are either HEBI's own (`hebi` style: X-series actuators, X5 links and brackets, HEBI's connector rule) or
# made up (`generic` style: actuators of any mass, torque, height and joint range; links of any length, offset and
# twist that may also follow each other; elbow brackets; pedestal or tilted mounts), so that a network trained on
# them has seen kits unlike HEBI's. Every kit can reach about a metre: at least one link is LONG_LINK or longer.
LONG_LINK = 0.35
KIT_RANGES = {
    "bases": (1, 3), "actuators": (1, 4), "links": (1, 10), "brackets": (0, 4), "tools": (1, 2),
    "link_length": (0.06, 0.60), "tool_mass": (0.05, 1.0), "tool_length": (0.02, 0.20),
    "actuator_mass": (0.2, 1.6), "actuator_torque": (3.0, 80.0), "actuator_height": (0.025, 0.10),
    "pedestal_height": (0.05, 0.30),
}
TORQUE_SHARE = 1 / 3  # of the kits that declare torque checks
MOUNTS = {"up": (0.0, 0.0, 0.0), "side": (0.0, math.pi / 2, 0.0), "down": (math.pi, 0.0, 0.0)}


def _count(rng, key) -> int:
    lo, hi = KIT_RANGES[key]
    return int(rng.integers(lo, hi + 1))


def _uniform(rng, key) -> float:
    lo, hi = KIT_RANGES[key]
    return float(rng.uniform(lo, hi))


def _generic_actuator(rng, name: str) -> Module:
    mass = _uniform(rng, "actuator_mass")
    lo, hi = KIT_RANGES["actuator_torque"]
    torque = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    height = _uniform(rng, "actuator_height")
    limit = math.pi if rng.random() < 0.6 else float(rng.uniform(math.pi / 2, math.pi))
    side = 0.05 + 0.05 * mass
    housing = Shape("box", (side, side * 0.8, height * 0.9), Origin((0, 0, height / 2)))
    inertia = mass * side ** 2 / 6
    return Module(name, "actuator", (hebi.MOUNT, hebi.LINK_END), hebi.FLANGE, Origin((0, 0, height)), mass,
                  (0, 0, height / 2), (inertia, inertia, inertia, 0, 0, 0), Joint(-limit, limit, torque),
                  (housing,), f"generic actuator, {mass:.2f} kg, {torque:.1f} Nm, joint +-{limit:.2f} rad")


def _generic_link(rng, name: str, length: float, chainable: bool) -> Module:
    twist = float(rng.choice([0.0, math.pi / 2, -math.pi / 2, math.pi]))
    offset = float(rng.uniform(0.0, 0.06))
    radius = float(rng.uniform(0.012, 0.035))
    mass = float(rng.uniform(0.3, 1.5)) * length + float(rng.uniform(0.05, 0.3))
    rod = mass * length ** 2 / 12
    body = Shape("cylinder", (radius, max(length - 2 * radius, 0.01)), Origin((length / 2, 0, offset), (0, math.pi / 2, 0)))
    inputs = (hebi.FLANGE, hebi.LINK_END) if chainable else (hebi.FLANGE,)
    return Module(name, "link", inputs, hebi.LINK_END, Origin((length, 0, 2 * offset), (twist, 0, 0)), mass,
                  (length / 2, 0, offset), (0, rod, rod, 0, 0, 0), None, (body,),
                  f"generic link, {length:.3f} m, twist {twist:.2f} rad")


def _generic_bracket(rng, name: str) -> Module:
    y, z = float(rng.uniform(0.02, 0.08)) * rng.choice([-1, 1]), float(rng.uniform(0.03, 0.10))
    mass = float(rng.uniform(0.05, 0.4))
    roll = math.copysign(math.pi / 2, -y)
    body = Shape("box", (0.04, abs(y), z), Origin((0, y / 2, z / 2)))
    i = 0.4 * mass * 0.06 ** 2
    return Module(name, "bracket", (hebi.FLANGE,), hebi.LINK_END, Origin((0, y, z), (roll, 0, 0)), mass,
                  (0, y / 2, z / 2), (i, i, i, 0, 0, 0), None, (body,), "generic elbow bracket")


def share_problem(**shares: float) -> tuple[str, str] | None:
    """The first of `random_kit`'s shares outside [0, 1], as (its name as given, the problem), or None."""
    for what, share in shares.items():
        if not 0.0 <= share <= 1.0:
            return what, f"must be within [0, 1], got {share}"
    return None


def random_kit(rng: np.random.Generator, name: str = "kit", n_max: int = N_MAX, torque_share: float = TORQUE_SHARE,
               pedestals: float = 0.0, broad: float = 0.0, hebi_share: float = 0.5) -> ModuleSet:
    """A random catalogue: 1-3 mounts, 1-4 actuator types, 1-10 links, 0-4 brackets, 1-2 tools (`KIT_RANGES`), each
    part HEBI's own or made up (`hebi_share` of the kits, half by default, are all-HEBI; the others mix both styles part by part).
    `torque_share` of the kits (a third) declare torque checks; the others have their actuators' torques but do not
    ask for the check. `pedestals`: the share of made-up mounts that stand on a pedestal (`pedestal_height`), so
    the first joint sits above the world origin. `broad`: the share of made-up mounts and brackets drawn from a wider
    family (`_broad_mount`, `_broad_bracket`: any tilt; straight spacers, sideways offsets and brackets turned about
    any axis, not only elbows). With the defaults a seed draws the same kits as before any option existed."""
    problem = share_problem(torque_share=torque_share, pedestals=pedestals, broad=broad, hebi_share=hebi_share)
    if problem:
        raise ValueError("random_kit: {} {}".format(*problem))
    all_hebi = rng.random() < hebi_share

    def hebi_style() -> bool:
        return all_hebi or rng.random() < 0.5

    modules: list[Module] = []
    for k, mount in enumerate(rng.choice(list(MOUNTS), size=_count(rng, "bases"), replace=False)):
        rpy = MOUNTS[str(mount)]
        height = 0.0
        if not hebi_style():  # a mount, possibly tilted, possibly on a pedestal
            if broad and rng.random() < broad:
                rpy = _broad_mount(rng)
            else:
                rpy = tuple(float(a) for a in np.asarray(rpy) + rng.normal(0, 0.2, 3))
            if pedestals and rng.random() < pedestals:
                height = round(_uniform(rng, "pedestal_height"), 3)
        if height:
            modules.append(Module(f"base-{k}", "base", (), hebi.MOUNT, Origin((0.0, 0.0, height), rpy),
                                  description=f"random mount on a {height} m pedestal"))
        else:
            modules.append(hebi.base(f"base-{k}", rpy, "random mount"))
    hebi_types = list(rng.permutation(list(hebi.ACTUATORS)))
    for k in range(_count(rng, "actuators")):
        if hebi_style() and hebi_types:
            modules.append(hebi.actuator(f"actuator-{k}", str(hebi_types.pop())))
        else:
            modules.append(_generic_actuator(rng, f"actuator-{k}"))
    n_links = _count(rng, "links")
    lengths = [_uniform(rng, "link_length") for _ in range(n_links)]
    lengths[int(rng.integers(n_links))] = float(rng.uniform(LONG_LINK, KIT_RANGES["link_length"][1]))
    chainable = not all_hebi and rng.random() < 0.5
    for k, length in enumerate(lengths):
        if hebi_style() and not chainable:
            modules.append(hebi.x5_link(f"link-{k}", round(length, 3), float(rng.choice([0.0, math.pi / 2]))))
        else:
            modules.append(_generic_link(rng, f"link-{k}", length, chainable))
    for k in range(_count(rng, "brackets")):
        if hebi_style():
            modules.append(hebi.bracket(f"bracket-{k}", str(rng.choice(list(hebi.BRACKETS)))))
        elif broad and rng.random() < broad:
            modules.append(_broad_bracket(rng, f"bracket-{k}"))
        else:
            modules.append(_generic_bracket(rng, f"bracket-{k}"))
    for k in range(_count(rng, "tools")):
        modules.append(hebi.tool(f"tool-{k}", round(_uniform(rng, "tool_mass"), 3),
                                 round(_uniform(rng, "tool_length"), 3)))
    order = rng.permutation(len(modules))  # catalogue order carries no meaning
    torque = rng.random() < torque_share
    description = "random kit (modsyn.synthetic.random_kit)" + ("; torque limits checked" if torque else "")
    return ModuleSet(name, [modules[i] for i in order], n_max, description, checks=("torque",) if torque else ())


def _rotation(axis, angle: float) -> np.ndarray:
    """The rotation by `angle` about the unit vector `axis`."""
    return quaternion_matrix([math.cos(angle / 2), *(math.sin(angle / 2) * np.asarray(axis, dtype=float))])


def _random_rotation(rng, angle: float) -> np.ndarray:
    """A rotation by `angle` about an axis drawn uniformly on the sphere."""
    axis = rng.normal(size=3)
    return _rotation(axis / np.linalg.norm(axis), angle)


def _broad_mount(rng) -> tuple[float, float, float]:
    """A mount turned by up to 180 degrees about a random axis (upright, angled, wall and ceiling mounts alike)."""
    return matrix_rpy(_random_rotation(rng, float(rng.uniform(0.0, math.pi))))


BROAD_TURNS = ("none", "quarter", "any")  # a broad bracket's rotation: a spacer, a right angle, any angle


def _broad_bracket(rng, name: str) -> Module:
    """A bracket from an actuator's flange to the next actuator: any offset (up to 8 cm sideways, 2-12 cm along the
    axis), turned not at all (a spacer), by a right angle about a random horizontal axis, or by any angle about any
    axis. The training kits' elbows (`_generic_bracket`) always turn by a right angle about x, so a network trained on
    them alone reads every bracket as an elbow."""
    xyz = (float(rng.uniform(-0.08, 0.08)), float(rng.uniform(-0.08, 0.08)), float(rng.uniform(0.02, 0.12)))
    turn = BROAD_TURNS[int(rng.integers(len(BROAD_TURNS)))]
    if turn == "none":
        rpy = (0.0, 0.0, 0.0)
    elif turn == "quarter":
        heading = float(rng.uniform(-math.pi, math.pi))
        rpy = matrix_rpy(_rotation((math.cos(heading), math.sin(heading), 0.0), math.pi / 2))
    else:
        rpy = matrix_rpy(_random_rotation(rng, float(rng.uniform(0.0, math.pi))))
    mass = float(rng.uniform(0.05, 0.4))
    centre = tuple(c / 2 for c in xyz)
    body = Shape("box", (max(abs(xyz[0]), 0.03), max(abs(xyz[1]), 0.03), xyz[2]), Origin(centre))
    i = 0.4 * mass * 0.06 ** 2
    return Module(name, "bracket", (hebi.FLANGE,), hebi.LINK_END, Origin(xyz, rpy), mass, centre,
                  (i, i, i, 0, 0, 0), None, (body,), f"broad bracket ({turn} turn)")


if __name__ == "__main__":
    import sys
    print(write_catalogue(int(sys.argv[1]) if len(sys.argv) > 1 else 30, Path(sys.argv[2] if len(sys.argv) > 2 else ".")))
