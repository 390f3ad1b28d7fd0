"""A catalogue from HRDF files: every distinct element of a user's kit as a module, the three standard base mounts
and each file's own base frame where it is not one of them, and the 0.1 kg tool; plus each file's robot as an
arrangement of that catalogue."""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from .. import hebi
from ..arrangement import Arrangement
from ..module import Module, Origin, matrix_rpy
from ..moduleset import N_MAX, ModuleSet, hardware_checks
from .mapping import TOL, data_key, element_module
from .read import HrdfRobot, check_interfaces, read_hrdf


@dataclass(frozen=True)
class HrdfImport:
    module_set: ModuleSet
    robots: tuple[HrdfRobot, ...]
    chains: tuple[tuple[str, ...], ...]          # module names of each file's robot, base to end-effector
    arrangements: tuple[Arrangement | None, ...]  # None where the chain is no modsyn arrangement ...
    problems: tuple[str, ...]                     # ... and why ("" where it is)


def _safe(text: str) -> str:
    return re.sub(r"[\s>]+", "_", text) or "hrdf"


def import_hrdf(paths: Iterable[str | Path], name: str, description: str = "", n_max: int | None = None) \
        -> HrdfImport:
    """A catalogue from the elements of HRDF files, plus each file's robot as an arrangement of it."""
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("no HRDF files given")
    robots = [read_hrdf(p) for p in paths]
    bases = [m for m in hebi.hebi_11().modules if m.kind == "base"]
    found: dict[str, Module] = {}      # data key -> module
    names: dict[str, int] = {}         # part name -> parts that asked for it, to number variants
    by_name: dict[str, Module] = {m.name: m for m in bases}
    chains = []

    def add(m: Module) -> str:
        key = data_key(m)
        for known in list(bases) + list(found.values()):
            if data_key(known) == key:
                return known.name
        stem = m.name
        names[stem] = names.get(stem, 0) + 1
        if names[stem] > 1 or stem in by_name:
            k = names[stem]
            while f"{stem}-{k}" in by_name:
                k += 1
            m = dataclasses.replace(m, name=f"{stem}-{k}")
        found[key] = m
        by_name[m.name] = m
        return m.name

    for robot in robots:
        check_interfaces(robot)
        chain = []
        base = next((b for b in bases if np.allclose(b.transform.matrix, robot.base, atol=TOL)), None)
        if base is None:
            R, t = robot.base[:3, :3], robot.base[:3, 3]
            stem, k = f"base-{_safe(robot.path.stem)}", 1
            while (f"{stem}-{k}" if k > 1 else stem) in by_name:
                k += 1
            base = Module(f"{stem}-{k}" if k > 1 else stem, "base", (), hebi.MOUNT, Origin(tuple(t), matrix_rpy(R)),
                          description=f"the base frame of {robot.path.name}")
            bases.append(base)
            by_name[base.name] = base
        chain.append(base.name)
        for el in robot.elements:
            chain.append(add(element_module(el)))
        if not robot.elements or robot.elements[-1].tag != "end-effector":
            # HRDF puts an implicit end-effector frame at the end of a chain without one
            chain.append(add(Module("end-effector", "end_effector", (hebi.FLANGE, hebi.LINK_END), None,
                                    description="HRDF Custom end-effector (massless)")))
        chains.append(tuple(chain))

    tool = hebi.tool()
    mods = list(found.values())
    order = ("actuator", "link", "bracket", "end_effector")
    ordered = bases + [m for kind in order for m in mods if m.kind == kind]
    if not any(data_key(m) == data_key(tool) for m in ordered):
        ordered.append(tool)  # a usable set needs an end-effector that fits after a link or an actuator alike
    longest = max(len(c) for c in chains)
    n_max = int(n_max) if n_max is not None else max(N_MAX, longest)
    files = ", ".join(p.name for p in paths)
    ms = ModuleSet(name, ordered, n_max, description or f"HEBI modules of {files} (HRDF import)",
                   checks=hardware_checks(ordered))
    arrangements, problems = [], []
    for chain in chains:
        try:
            arrangements.append(Arrangement.from_names(ms, chain))
            problems.append("")
        except ValueError as e:
            arrangements.append(None)
            problems.append(str(e))
    return HrdfImport(ms, tuple(robots), tuple(chains), tuple(arrangements), tuple(problems))


def module_set_from_hrdf(paths: Iterable[str | Path], name: str, description: str = "",
                         n_max: int | None = None) -> ModuleSet:
    return import_hrdf(paths, name, description, n_max).module_set
