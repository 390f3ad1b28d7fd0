"""HEBI X-series parts: masses, frames and torques from the project's hardware reference (HRDF v1.6 frame rules),
and builders of modules from them.

The shipped catalogues `hebi-11.json` and `hebi-16-torque.json` (package `modsyn_module_sets`) are written by
`python -m modsyn.hebi module_sets`; the HRDF importer builds a user's kit with the same builders, and users
assembling their own HEBI inventory in Python call them directly.
"""
from __future__ import annotations

import math
from pathlib import Path

from .files import save_data_file
from .module import Joint, Module, Origin, Shape
from .moduleset import ModuleSet

# Connector types encode HEBI's interface rules: a base or a link/bracket feeds an actuator; an actuator output
# feeds a link, a bracket or an end-effector; an end-effector takes either output.
MOUNT, FLANGE, LINK_END = "mount", "actuator-output", "link-output"

# Collision shapes are inset from the housings by this much on every face, so that parts which touch at an
# interface (e.g. two actuators on a light bracket) are not counted as interpenetrating.
INSET = 0.002

ACTUATORS = {
    # type: (mass kg, peak torque Nm, max speed rad/s, output height m, housing z m, series)
    "X5-1": (0.315, 2.5, 9.425, 0.03105, 0.031, "X5"),
    "X5-4": (0.335, 7.0, 3.351, 0.03105, 0.031, "X5"),
    "X5-9": (0.360, 13.0, 1.466, 0.03105, 0.031, "X5"),
    "X8-3": (0.460, 7.0, 8.796, 0.0451, 0.045, "X8"),
    "X8-9": (0.480, 20.0, 3.142, 0.0451, 0.045, "X8"),
    "X8-16": (0.500, 38.0, 1.571, 0.0451, 0.045, "X8"),
}
COM = {"X5": (-0.0142, -0.0031, 0.0165), "X8": (-0.0145, -0.0031, 0.0242)}
INERTIA = {"X5": (1.5e-4, 2.55e-4, 3.5e-4, 3.41e-5, 1.18e-5, 2.29e-6),
           "X8": (2.46e-4, 3.8e-4, 4.63e-4, 4.44e-5, 2.66e-5, 4.22e-6)}
HOUSING_XY = (0.110, 0.076)

LINK_D = 0.02        # cap offset d of the X5 link
LINK_RADIUS = 0.016  # tube radius
CAP = 0.04           # cap cube edge

BRACKETS = {
    # type: (mass, output xyz, output roll, com)
    "X5LightLeft": (0.100, (0, 0.043, 0.040), -math.pi / 2, (0, 0.0215, 0.02)),
    "X5LightRight": (0.100, (0, -0.043, 0.040), math.pi / 2, (0, -0.0215, 0.02)),
    "X5HeavyLeftOutside": (0.215, (0, 0.0375, 0.055), -math.pi / 2, (0, 0.01875, 0.0275)),
    "X5HeavyLeftInside": (0.215, (0, -0.0225, 0.055), -math.pi / 2, (0, -0.01125, 0.0275)),
    "X5HeavyRightOutside": (0.215, (0, -0.0375, 0.055), math.pi / 2, (0, -0.01875, 0.0275)),
    "X5HeavyRightInside": (0.215, (0, 0.0225, 0.055), math.pi / 2, (0, 0.01125, 0.0275)),
}


def _box(size, xyz, rpy=(0, 0, 0)) -> Shape:
    return Shape("box", tuple(max(s - 2 * INSET, 1e-3) for s in size), Origin(xyz, rpy))


def base(name: str, rpy=(0.0, 0.0, 0.0), description: str = "") -> Module:
    """A massless mount at the world origin; `rpy` turns the first joint axis (identity: +z)."""
    return Module(name, "base", (), MOUNT, Origin((0, 0, 0), rpy), description=description)


def actuator(name: str, hebi_type: str, lower=-math.pi, upper=math.pi) -> Module:
    mass, torque, speed, height, housing_z, series = ACTUATORS[hebi_type]
    com = COM[series]
    housing = _box((*HOUSING_XY, housing_z), (com[0], com[1], housing_z / 2))
    return Module(name, "actuator", (MOUNT, LINK_END), FLANGE, Origin((0, 0, height)), mass, com, INERTIA[series],
                  Joint(lower, upper, torque, speed), (housing,),
                  f"HEBI {hebi_type}: {mass} kg, {torque} Nm peak, joint about output z")


def x5_link(name: str, extension: float, twist: float) -> Module:
    """X5 tube link: output at (e, -d sin t, d (1 + cos t)), rotated Rx(t); mass 0.4 e + 0.199 kg (libhebi)."""
    e, t, d = extension, twist, LINK_D
    mass = 0.4 * e + 0.199
    rod = mass * e * e / 12.0
    shapes = [_box((CAP, CAP, CAP), (0, 0, d)), _box((CAP, CAP, CAP), (e, 0, d))]
    tube = e - CAP
    if tube > 0:
        shapes.append(Shape("cylinder", (LINK_RADIUS, tube), Origin((e / 2, 0, d), (0, math.pi / 2, 0))))
    return Module(name, "link", (FLANGE,), LINK_END,
                  Origin((e, -d * math.sin(t), d * (1 + math.cos(t))), (t, 0, 0)),
                  mass, (e / 2, 0, d), (0.0, rod, rod, 0.0, 0.0, 0.0), None, tuple(shapes),
                  f"HEBI X5 link, extension {e} m, twist {t:.4f} rad")


def bracket(name: str, hebi_type: str) -> Module:
    mass, xyz, roll, com = BRACKETS[hebi_type]
    i = 0.4 * mass * 0.06 ** 2  # inertia of a sphere of r = 0.06 m, as the reference gives
    # the bracket's body: the volume between the actuator output and the next actuator's input face
    size = (0.05, abs(xyz[1]), xyz[2])
    body = _box(size, (0, xyz[1] / 2, xyz[2] / 2))
    return Module(name, "bracket", (FLANGE,), LINK_END, Origin(xyz, (roll, 0, 0)), mass, com, (i, i, i, 0, 0, 0),
                  None, (body,), f"HEBI {hebi_type} bracket")


def tool(name: str = "tool", mass: float = 0.1, length: float = 0.05, radius: float = 0.015) -> Module:
    """A cylindrical tool; its output frame is the tip, whose z axis is the tool axis n_EE."""
    ixx = mass * (3 * radius ** 2 + length ** 2) / 12.0
    izz = mass * radius ** 2 / 2.0
    return Module(name, "end_effector", (FLANGE, LINK_END), None, Origin((0, 0, length)), mass, (0, 0, length / 2),
                  (ixx, ixx, izz, 0, 0, 0), None,
                  (Shape("cylinder", (radius, length - 2 * INSET), Origin((0, 0, length / 2))),),
                  f"tool, {mass} kg, tip {length} m along z")


def hebi_11() -> ModuleSet:
    return ModuleSet("hebi-11", [
        base("base-up", (0, 0, 0), "mount, first joint axis +z"),
        base("base-side", (0, math.pi / 2, 0), "mount, first joint axis +x"),
        base("base-down", (math.pi, 0, 0), "mount, first joint axis -z"),
        actuator("X5-9", "X5-9"),
        x5_link("link-0.25", 0.25, 0.0),
        x5_link("link-0.25-twist", 0.25, math.pi / 2),
        x5_link("link-0.50", 0.50, 0.0),
        x5_link("link-0.50-twist", 0.50, math.pi / 2),
        bracket("bracket-light-right", "X5LightRight"),
        bracket("bracket-heavy-right-outside", "X5HeavyRightOutside"),
        tool(),
    ], description="The paper's 11 HEBI module types: 3 base mounts, X5-9, 4 X5 links, 2 brackets, a tool")


def hebi_16_torque() -> ModuleSet:
    extra = [
        actuator("X8-16", "X8-16"),
        x5_link("link-0.125", 0.125, 0.0),
        x5_link("link-0.125-twist", 0.125, math.pi / 2),
        x5_link("link-0.375", 0.375, 0.0),
        x5_link("link-0.375-twist", 0.375, math.pi / 2),
    ]
    return ModuleSet("hebi-16-torque", hebi_11().modules + tuple(extra),
                     description="hebi-11 plus X8-16 and four more links; actuator torque limits checked",
                     checks=("torque",))


def write_catalogues(folder: str | Path) -> None:
    """Write hebi-11.json and hebi-16-torque.json (which extends hebi-11 and holds only its own modules)."""
    folder = Path(folder)
    hebi_11().save(folder / "hebi-11.json")
    full = hebi_16_torque().to_dict()
    full["extends"] = "hebi-11"
    full["modules"] = full["modules"][len(hebi_11()):]
    save_data_file(full, folder / "hebi-16-torque.json")


if __name__ == "__main__":  # python -m modsyn.hebi module_sets: the core knows no catalogue package's folder
    import sys
    write_catalogues(sys.argv[1] if len(sys.argv) > 1 else ".")
