"""The catalogues the universal network is benchmarked on and never trained on (`bench/catalogues/`).

- `kit-heldout-9001.json`: `modsyn.synthetic.random_kit` drawn with seed 9001. Training draws its kits from seed 0's
  stream and validates on seed [2020, 1]'s, so this kit is fresh.
- `kit-heldout-9002.json`: the same with seed 9002 (session 17), a second fresh kit of the generator: a kit that
  served no choice and no earlier table, for what the first may owe to the sessions it has been measured in.
- `handmade-6dof.json`: parts unlike hebi-11, written by hand: a 0.12 m pedestal mount, a heavy shoulder actuator
  (1.4 kg, 60 Nm, +-2.8 rad, 8 cm tall) and a light wrist actuator (0.45 kg, 9 Nm, +-2.0 rad); round links of 0.30,
  0.45 and 0.60 m with an 8 cm offset, one of them turned by -pi/2; a 90 degree elbow; a 0.35 kg gripper 0.12 m long.
  Torque limits checked.
- `handmade-c.json` (session 18): a second hand-written benchmark kit, written before any run on it (handmade-6dof's
  50 protocol sets hold 2 proven infeasible, so 48/50 there is out of any method's reach): a floor plate and a
  0.25 m column; three actuators (2.0 kg 80 Nm +-3.0 rad, 0.9 kg 30 Nm +-2.6 rad, 0.35 kg 6 Nm +-3.1 rad); light
  tubes (0.5 kg/m) of 0.25, 0.40 (turned by +pi/2) and 0.55 m with a 4 cm offset; a 90 degree knuckle and a 45 degree
  bracket; a 0.2 kg suction cup 0.08 m long and a 0.6 kg spindle 0.18 m long. Torque limits checked.
- `kit-heldout-9003.json` (session 23): the generator with seed 9003, drawn before any run on it, with `handmade-d`
  the fresh pair for the final check of a candidate (9001, 9002 and handmade-c had served in many sessions' tables).
- `handmade-d.json` (session 23): a third hand-written benchmark kit, written before any run on it: a 8 cm riser and
  a mount tilted by 30 degrees; four actuators (2.6 kg 120 Nm +-2.4 rad, 1.2 kg 45 Nm +-3.1 rad, 0.6 kg 15 Nm
  +-1.6 rad, 0.25 kg 4 Nm +-3.1 rad): two of them with a narrow range; square extrusions (1.5 kg/m) of 0.15 m with no
  offset, 0.30 m twisted by -pi/2 and 0.70 m with a 6 cm offset; a 60 degree bracket and a 0.10 m straight riser; a
  1.0 kg torch 0.25 m long and a 0.1 kg camera 0.05 m long. Torque limits checked.
- `../dev_catalogues/handmade-dev-b.json`: a second hand-written kit, for development only (choosing among training
  checkpoints, so that no checkpoint is picked on a benchmark catalogue); never in a benchmark table. A 5 cm floor
  flange and a mount tilted by 45 degrees; three actuators (40, 20 and 5 Nm); square bars of 0.20 m (twisted by
  +pi/2), 0.35 m and 0.50 m with a 5 cm offset; a straight spacer (6 cm sideways, no turn) and a right-angle bracket;
  a 0.20 m probe. Torque limits checked.

`python bench/heldout_kits.py` rewrites the files; the same code always gives the same catalogues.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from modsyn import hebi
from modsyn.module import Joint, Module, Origin, Shape
from modsyn.moduleset import ModuleSet
from modsyn.synthetic import random_kit

FOLDER = Path(__file__).parent / "catalogues"
DEV_FOLDER = Path(__file__).parent / "dev_catalogues"
HELDOUT_SEEDS = (9001, 9002, 9003)


def _actuator(name, mass, torque, limit, height, side):
    inertia = mass * side ** 2 / 6
    return Module(name, "actuator", (hebi.MOUNT, hebi.LINK_END), hebi.FLANGE, Origin((0, 0, height)), mass,
                  (0, 0, height / 2), (inertia,) * 3 + (0, 0, 0), Joint(-limit, limit, torque),
                  (Shape("box", (side, side, height * 0.9), Origin((0, 0, height / 2))),),
                  f"{mass} kg, {torque} Nm, +-{limit} rad")


def _link(name, length, twist, offset=0.08, radius=0.025, per_metre=0.9, square=False):
    mass = per_metre * length + 0.15
    rod = mass * length ** 2 / 12
    return Module(name, "link", (hebi.FLANGE,), hebi.LINK_END, Origin((length, 0, offset), (twist, 0, 0)), mass,
                  (length / 2, 0, offset / 2), (0, rod, rod, 0, 0, 0), None,
                  (Shape("box", (length - 2 * radius, 2 * radius, 2 * radius), Origin((length / 2, 0, offset / 2))),)
                  if square else
                  (Shape("cylinder", (radius, length - 2 * radius), Origin((length / 2, 0, offset / 2),
                                                                           (0, math.pi / 2, 0))),),
                  f"{'square bar' if square else 'round link'} {length} m, offset {offset} m, twist {twist:.3f}")


def handmade() -> ModuleSet:
    pedestal = Module("pedestal", "base", (), hebi.MOUNT, Origin((0, 0, 0.12)), 0.0,
                      shapes=(), description="0.12 m pedestal, first joint axis +z")
    side_mount = Module("wall-mount", "base", (), hebi.MOUNT, Origin((0, 0, 0), (0, math.pi / 2, 0)),
                        description="wall mount, first joint axis +x")
    elbow = Module("elbow-90", "bracket", (hebi.FLANGE,), hebi.LINK_END, Origin((0, -0.06, 0.07), (math.pi / 2, 0, 0)),
                   0.25, (0, -0.03, 0.035), (1e-4,) * 3 + (0, 0, 0), None,
                   (Shape("box", (0.05, 0.05, 0.06), Origin((0, -0.03, 0.035))),), "90 degree elbow")
    gripper = hebi.tool("gripper", 0.35, 0.12, 0.03)
    return ModuleSet("handmade-6dof", [
        pedestal, side_mount,
        _actuator("shoulder-60", 1.4, 60.0, 2.8, 0.08, 0.11),
        _actuator("wrist-9", 0.45, 9.0, 2.0, 0.04, 0.06),
        _link("round-0.30", 0.30, 0.0), _link("round-0.45", 0.45, 0.0), _link("round-0.60-turned", 0.60, -math.pi / 2),
        elbow, gripper,
    ], description="hand-written kit unlike hebi-11 (bench/heldout_kits.py)", checks=("torque",))


def _bracket(name, xyz, rpy, mass, description):
    return Module(name, "bracket", (hebi.FLANGE,), hebi.LINK_END, Origin(xyz, rpy), mass,
                  tuple(c / 2 for c in xyz), (1e-4,) * 3 + (0, 0, 0), None,
                  (Shape("box", (0.05, 0.05, 0.05), Origin(tuple(c / 2 for c in xyz))),), description)


def handmade_dev_b() -> ModuleSet:
    flange = Module("floor-flange", "base", (), hebi.MOUNT, Origin((0, 0, 0.05)), description="5 cm floor flange")
    tilted = Module("tilted-mount", "base", (), hebi.MOUNT, Origin((0, 0, 0.05), (0, math.pi / 4, 0)),
                    description="mount tilted by 45 degrees about y")
    return ModuleSet("handmade-dev-b", [
        flange, tilted,
        _actuator("drive-40", 1.1, 40.0, 3.1, 0.07, 0.09),
        _actuator("drive-20", 0.7, 20.0, 2.5, 0.06, 0.08),
        _actuator("drive-5", 0.3, 5.0, 1.8, 0.035, 0.05),
        _link("bar-0.20-twisted", 0.20, math.pi / 2, 0.05, 0.02, 1.2, square=True),
        _link("bar-0.35", 0.35, 0.0, 0.05, 0.02, 1.2, square=True),
        _link("bar-0.50", 0.50, 0.0, 0.05, 0.02, 1.2, square=True),
        _bracket("offset-bracket", (0.06, 0, 0.05), (0, 0, 0), 0.15, "6 cm sideways offset"),
        _bracket("right-angle", (0, 0.05, 0.05), (-math.pi / 2, 0, 0), 0.2, "right-angle bracket"),
        hebi.tool("probe", 0.15, 0.20, 0.015),
    ], description="hand-written development kit, never benchmarked (bench/heldout_kits.py)", checks=("torque",))


def handmade_c() -> ModuleSet:
    plate = Module("floor-plate", "base", (), hebi.MOUNT, Origin((0, 0, 0.02)), description="2 cm floor plate")
    column = Module("column-0.25", "base", (), hebi.MOUNT, Origin((0, 0, 0.25)), description="0.25 m column")
    return ModuleSet("handmade-c", [
        plate, column,
        _actuator("hip-80", 2.0, 80.0, 3.0, 0.10, 0.13),
        _actuator("elbow-30", 0.9, 30.0, 2.6, 0.07, 0.09),
        _actuator("wrist-6", 0.35, 6.0, 3.1, 0.04, 0.05),
        _link("tube-0.25", 0.25, 0.0, 0.04, 0.02, 0.5),
        _link("tube-0.40-turned", 0.40, math.pi / 2, 0.04, 0.02, 0.5),
        _link("tube-0.55", 0.55, 0.0, 0.04, 0.02, 0.5),
        _bracket("knuckle-90", (0, 0.05, 0.06), (-math.pi / 2, 0, 0), 0.2, "90 degree knuckle"),
        _bracket("bracket-45", (0, 0.04, 0.05), (-math.pi / 4, 0, 0), 0.15, "45 degree bracket"),
        hebi.tool("suction-cup", 0.2, 0.08, 0.02),
        hebi.tool("spindle", 0.6, 0.18, 0.03),
    ], description="second hand-written benchmark kit unlike hebi-11 (bench/heldout_kits.py)", checks=("torque",))


def handmade_d() -> ModuleSet:
    riser = Module("riser-0.08", "base", (), hebi.MOUNT, Origin((0, 0, 0.08)), description="8 cm riser")
    tilted = Module("tilted-30", "base", (), hebi.MOUNT, Origin((0, 0, 0.04), (math.pi / 6, 0, 0)),
                    description="mount tilted by 30 degrees about x")
    return ModuleSet("handmade-d", [
        riser, tilted,
        _actuator("base-120", 2.6, 120.0, 2.4, 0.12, 0.14),
        _actuator("arm-45", 1.2, 45.0, 3.1, 0.08, 0.10),
        _actuator("fore-15", 0.6, 15.0, 1.6, 0.06, 0.07),
        _actuator("hand-4", 0.25, 4.0, 3.1, 0.035, 0.045),
        _link("extrusion-0.15", 0.15, 0.0, 0.0, 0.02, 1.5, square=True),
        _link("extrusion-0.30-twisted", 0.30, -math.pi / 2, 0.03, 0.02, 1.5, square=True),
        _link("extrusion-0.70", 0.70, 0.0, 0.06, 0.025, 1.5, square=True),
        _bracket("bracket-60", (0, 0.04, 0.05), (-math.pi / 3, 0, 0), 0.18, "60 degree bracket"),
        _bracket("riser-0.10", (0, 0, 0.10), (0, 0, 0), 0.2, "0.10 m straight riser"),
        hebi.tool("torch", 1.0, 0.25, 0.03),
        hebi.tool("camera", 0.1, 0.05, 0.025),
    ], description="third hand-written benchmark kit unlike hebi-11 (bench/heldout_kits.py)", checks=("torque",))


def heldout_kit(seed: int = HELDOUT_SEEDS[0]) -> ModuleSet:
    return random_kit(np.random.default_rng(seed), f"kit-heldout-{seed}")


if __name__ == "__main__":
    kits = [(FOLDER, heldout_kit(seed)) for seed in HELDOUT_SEEDS]
    for folder, ms in (*kits, (FOLDER, handmade()), (FOLDER, handmade_c()), (FOLDER, handmade_d()), (DEV_FOLDER, handmade_dev_b())):
        folder.mkdir(exist_ok=True)
        ms.save(folder / f"{ms.name}.json")
        print(folder / f"{ms.name}.json", len(ms), "modules:", ", ".join(ms.names), "checks:", ms.checks)
