"""Synthetic HEBI-part catalogues of any size, for scaling studies: how search time grows with the number of module
types.

`synthetic(n)` always holds the 16 fixed parts (3 base mounts, the six X-series actuators X5-1 ... X8-16, the six X5
brackets, a tool) and fills the other n - 16 types with X5 tube links: extensions evenly spaced from 0.10 to 0.50 m
(rounded to the millimetre), each straight and twisted by pi/2, straight first. Nothing is random, so the same n always
gives the same catalogue; the actuators' torque limits are checked (the name ends in `-torque`, which makes the torque
evaluator part of the default stack). The shipped `synthetic-30-torque` is written by `python -m modsyn.synthetic`.
"""
from __future__ import annotations

import math
from pathlib import Path

from . import hebi
from .moduleset import ModuleSet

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
                     f"{n_types - FIXED} X5 links 0.10-0.50 m, 6 brackets, a tool; torque limits checked")


def write_catalogue(n_types: int = 30, folder: Path | None = None) -> Path:
    if folder is None:
        import modsyn_module_sets
        folder = Path(modsyn_module_sets.__file__).parent
    path = Path(folder) / f"synthetic-{n_types}-torque.json"
    synthetic(n_types).save(path)
    return path


if __name__ == "__main__":
    print(write_catalogue())
