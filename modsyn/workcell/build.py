"""Building a workcell: the family table, the loop over witness arms and scene draws, the final re-check, and the
seeded task files with their witnesses."""
from __future__ import annotations

import zlib
from pathlib import Path
from typing import Callable

import numpy as np

from ..arrangement import random_arrangement
from ..chain import Chain
from ..files import save_data_file
from ..task import Target, Task
from . import bins, random_boxes, shelf, table, wall
from .arm import CLOUD, WITNESS_JOINTS, WITNESS_REACH, Arm, base_keepout, near_base, torque_checked
from .layout import Params
from .witness import Witness, Workcell, witness_path

ARMS, SCENES_PER_ARM = 40, 8


FAMILIES: dict[str, tuple[Callable, set[str]]] = {
    "shelf": (shelf.build, {"yaw", "floor", "floor_height", "boards", "depth", "width", "gaps", "cone"}),
    "table": (table.build, {"yaw", "floor", "floor_height", "depth", "width", "thickness", "cone", "clutter"}),
    "bins": (bins.build, {"yaw", "floor", "floor_height", "bins", "wall", "cone"}),
    "wall": (wall.build, {"yaw", "floor", "floor_height", "kind", "distance", "offset", "thickness", "width", "height",
                     "radius"}),
    "random-boxes": (random_boxes.build, {"boxes", "thin", "rounded"}),
}


def build_workcell(family: str, rng: np.random.Generator, module_set, n_targets: int = 10, name: str | None = None,
                   **params) -> Workcell:
    """A workcell of `family` with `n_targets` targets, and the witness arm that reaches them all."""
    if family not in FAMILIES:
        raise ValueError(f"unknown workcell family {family!r} (families: {', '.join(FAMILIES)})")
    builder, allowed = FAMILIES[family]
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ValueError(f"workcell {family}: unknown parameter {unknown[0]} "
                         f"(parameters: {', '.join(sorted(allowed))})")
    if n_targets < 1:
        raise ValueError(f"workcell {family}: n_targets must be >= 1, got {n_targets}")
    torque, keepout = torque_checked(module_set), base_keepout(module_set)
    for attempt in range(ARMS * SCENES_PER_ARM):
        if attempt % SCENES_PER_ARM == 0:
            arm = _witness_arm(rng, module_set, torque)
        par = Params(params, rng)
        built = builder(rng, arm, n_targets, par, keepout)
        if built is not None and len(built[1]) == n_targets:
            return _finish(family, arm, built[1], built[0], par.used, keepout, name or family, module_set)
    raise ValueError(f"workcell {family}: no scene with {n_targets} reachable targets found for {module_set.name} "
                       f"({ARMS} witness arms tried)")


def _witness_arm(rng, ms, torque: bool) -> Arm:
    for _ in range(1000):
        a = random_arrangement(ms, rng, n_joints=int(rng.integers(WITNESS_JOINTS[0], WITNESS_JOINTS[1] + 1)))
        if WITNESS_REACH[0] <= Chain.of(a).reach <= WITNESS_REACH[1]:
            return Arm(a, rng, CLOUD, torque)
    raise ValueError(f"set {ms.name} has no arrangement with {WITNESS_JOINTS} joints of reach {WITNESS_REACH} m")


def _finish(family, arm: Arm, chosen, obstacles, scene, keepout, name, ms) -> Workcell:
    """Re-check every claim of the construction, then build the task as a task file is loaded."""
    if near_base(obstacles, keepout):
        raise AssertionError("an obstacle reaches into the base's surroundings")
    checker = arm.checker(obstacles)
    if not all(arm.sound(i) and arm.clear_of(i, obstacles, checker) for i in chosen):
        raise AssertionError("a witness configuration is not clear of the scene")
    kinds = {k: tuple(o for o in obstacles if o.kind == k) for k in ("box", "sphere", "cylinder")}
    task = Task(tuple(Target(arm.p[i], arm.n[i]) for i in chosen), boxes=kinds["box"], spheres=kinds["sphere"],
                cylinders=kinds["cylinder"], name=name, module_set=ms.name)
    task = Task.from_dict(task.to_dict())
    witness = Witness(arm.arrangement, tuple(tuple(float(x) for x in arm.q[i]) for i in chosen))
    return Workcell(task, witness, family, dict(scene))


def generate_workcell(family: str, rng: np.random.Generator, module_set, n_targets: int = 10, **params) -> Task:
    """The task of `build_workcell` (which also returns the witness)."""
    return build_workcell(family, rng, module_set, n_targets, **params).task


def set_rng(family: str, seed: int, index: int) -> np.random.Generator:
    """The random stream of set `index` of `seed` in `family`: each set can be regenerated alone."""
    return np.random.default_rng([int(seed), int(index), zlib.crc32(family.encode())])


def generate_workcell_files(outdir: str | Path, family: str, seed: int, count: int, module_set, n_targets: int = 10,
                            **params) -> list[Path]:
    """Write `count` task files `set-000.json` ... and their witnesses `witnesses/set-000.json`; same seed, same files."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(count):
        wc = build_workcell(family, set_rng(family, seed, i), module_set, n_targets,
                            name=f"{family}-seed{seed}-set{i:03d}", **params)
        path = outdir / f"set-{i:03d}.json"
        wc.task.save(path)
        save_data_file({**wc.witness_dict(), "seed": seed, "index": i}, witness_path(path))
        paths.append(path)
    return paths
