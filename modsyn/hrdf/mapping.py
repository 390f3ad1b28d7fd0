"""HRDF elements as catalogue modules, built with the `modsyn.hebi` builders so that their frames follow the same
reference rules as the built-in catalogues, and named as those catalogues name their parts."""
from __future__ import annotations

import dataclasses
import json
import math
import re
import warnings
from typing import Iterable

import numpy as np

from .. import hebi
from ..module import Module, Origin, matrix_rpy
from .formula import parse_formula, parse_rotation, parse_translation
from .read import (ACTUATOR_TYPES, BRACKET_TYPES, END_EFFECTOR_TYPES, LINK_TYPES, OTHER_ACTUATOR_TYPES,
                   OTHER_END_EFFECTOR_TYPES, OTHER_LINK_TYPES, OVERRIDES, HrdfElement)

# X5Parallel: mass and tip from the reference; the reference gives no centre of mass or inertia, so the gripper is
# modelled as the `tool` builder's uniform cylinder of that mass and length (an assumption, dynamics only).
X5_PARALLEL = {"mass": 0.2464, "length": 0.095, "radius": 0.03}
TOL = 1e-9  # two frames or inertias closer than this are the same part


def _enum(value: str, allowed: Iterable[str], others: Iterable[str], what: str, why: str) -> str:
    """Enums are matched case-insensitively (FORMAT.md), with a warning where the case differs."""
    for a in allowed:
        if a.lower() == str(value).lower():
            if a != value:
                warnings.warn(f"{what}: {value!r} read as {a!r} (HRDF enums are written {a!r})", stacklevel=3)
            return a
    if any(o.lower() == str(value).lower() for o in others):
        raise ValueError(f"{what}: type {value!r} is not supported: {why}")
    raise ValueError(f"{what}: unknown type {value!r}; expected one of {', '.join(allowed)}")


def _fmt_length(e: float) -> str:
    return f"{e:.2f}" if abs(round(e, 2) - e) < 1e-12 else f"{e:.6g}"


def link_name(extension: float, twist: float) -> str:
    """The catalogue's naming: `link-0.25`, `link-0.25-twist` (pi/2), otherwise the twist in degrees."""
    base = f"link-{_fmt_length(extension)}"
    if abs(twist) < 1e-12:
        return base
    if abs(twist - math.pi / 2) < 1e-12:
        return base + "-twist"
    return base + f"-twist-{math.degrees(twist):.6g}deg"


def bracket_name(hebi_type: str) -> str:
    words = re.findall(r"[A-Z][a-z]+", hebi_type[2:])
    return "bracket-" + "-".join(w.lower() for w in words)


def _apply_overrides(m: Module, attrs: dict, where: str) -> Module:
    if not any(k in attrs for k in OVERRIDES):
        return m
    mass = m.mass
    if "mass" in attrs:
        mass = parse_formula(attrs["mass"], f"{where} mass")
    elif "mass_offset" in attrs:
        mass = m.mass + parse_formula(attrs["mass_offset"], f"{where} mass_offset")
    if mass < 0:
        raise ValueError(f"{where}: mass {mass} kg is negative")
    com = np.array(m.com)
    if "com_trans" in attrs:
        com = parse_translation(attrs["com_trans"], f"{where} com_trans")
    elif "com_trans_offset" in attrs:
        com = com + parse_translation(attrs["com_trans_offset"], f"{where} com_trans_offset")
    inertia = list(m.inertia)
    for i, key in enumerate(("ixx", "iyy", "izz", "ixy", "ixz", "iyz")):
        if key in attrs:
            inertia[i] = parse_formula(attrs[key], f"{where} {key}")
    if "com_rot" in attrs:
        # HRDF gives the tensor in the rotated COM frame; modules hold it in input-frame axes
        R = parse_rotation(attrs["com_rot"], f"{where} com_rot")
        ixx, iyy, izz, ixy, ixz, iyz = inertia
        I = R @ np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) @ R.T
        inertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    return dataclasses.replace(m, mass=float(mass), com=tuple(com), inertia=tuple(inertia))


def x5_parallel(name: str = "X5Parallel") -> Module:
    m = hebi.tool(name, X5_PARALLEL["mass"], X5_PARALLEL["length"], X5_PARALLEL["radius"])
    # its input interface (X-AO-B) mates with an actuator output only, not with a link or bracket
    return dataclasses.replace(m, inputs=(hebi.FLANGE,),
                               description=f"HEBI X5Parallel gripper, {X5_PARALLEL['mass']} kg, tip "
                                           f"{X5_PARALLEL['length']} m along z (COM and inertia assumed)")


def element_module(el: HrdfElement) -> Module:
    """The catalogue module of one HRDF element, named as the built-in catalogues name their parts."""
    a, where = el.attrs, el.where
    if el.tag == "actuator":
        if "type" not in a:
            raise ValueError(f"{where}: needs a type")
        t = _enum(a["type"], ACTUATOR_TYPES, OTHER_ACTUATOR_TYPES, where,
                  "the hardware reference has facts for the X-series only")
        m = hebi.actuator(t, t)
    elif el.tag == "link":
        for key in ("type", "extension", "twist"):
            if key not in a:
                raise ValueError(f"{where}: needs {key}")
        _enum(a["type"], LINK_TYPES, OTHER_LINK_TYPES, where, "the hardware reference has facts for X5 links only")
        for key in ("input", "output"):
            if key in a:
                style = _enum(a[key], ("RightAngle", "Inline"), (), f"{where} {key}", "")
                if style != "RightAngle":
                    raise ValueError(f"{where}: {key}=\"Inline\" is not supported: the reference's link frames are "
                                     "those of right-angle ends")
        e = parse_formula(a["extension"], f"{where} extension")
        t = parse_formula(a["twist"], f"{where} twist")
        m = hebi.x5_link(link_name(e, t), e, t)
    elif el.tag == "bracket":
        if "type" not in a:
            raise ValueError(f"{where}: needs a type")
        t = _enum(a["type"], BRACKET_TYPES, tuple(b.replace("X5", p) for b in BRACKET_TYPES for p in ("R8", "RT25")),
                  where, "the hardware reference has facts for X5 brackets only")
        m = hebi.bracket(bracket_name(t), t)
    else:
        t = _enum(a.get("type", "Custom"), END_EFFECTOR_TYPES, OTHER_END_EFFECTOR_TYPES, where,
                  "the hardware reference has facts for the X5Parallel gripper only")
        if t == "X5Parallel":
            if "output_rot" in a or "output_trans" in a:
                raise ValueError(f"{where}: an X5Parallel's output frame is fixed; output_rot/output_trans are for "
                                 "Custom end-effectors")
            m = x5_parallel()
        else:
            T = np.eye(4)
            if "output_rot" in a:
                T[:3, :3] = parse_rotation(a["output_rot"], f"{where} output_rot")
            if "output_trans" in a:
                T[:3, 3] = parse_translation(a["output_trans"], f"{where} output_trans")
            m = Module("end-effector", "end_effector", (hebi.FLANGE, hebi.LINK_END), None,
                       Origin(tuple(T[:3, 3]), matrix_rpy(T[:3, :3])),
                       description="HRDF Custom end-effector")
    m = _apply_overrides(m, a, where)
    if el.tag == "end-effector" and t == "Custom":
        tool = hebi.tool()
        if same_data(m, tool):
            return tool  # an exported `tool` comes back as itself, collision shape included
        if m.mass == 0 and not any(k in a for k in OVERRIDES):
            m = dataclasses.replace(m, description="HRDF Custom end-effector (massless)")
    return m


def _rounded(x):
    if isinstance(x, float):
        return round(x, 12) + 0.0
    if isinstance(x, (list, tuple)):
        return [_rounded(v) for v in x]
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return x


def data_key(m: Module) -> str:
    d = m.to_dict()
    for k in ("name", "description"):
        d.pop(k, None)
    return json.dumps(_rounded(d), sort_keys=True)


def same_data(a: Module, b: Module) -> bool:
    """Same kinematics and inertia (connector names and collision shapes aside)."""
    return (a.kind == b.kind and np.allclose(a.transform.matrix, b.transform.matrix, atol=TOL)
            and abs(a.mass - b.mass) <= TOL and np.allclose(a.com, b.com, atol=TOL)
            and np.allclose(a.inertia, b.inertia, atol=TOL))
