"""Export: an arrangement of HEBI X-series modules as an HRDF chain. The base mount becomes the `<robot>` base frame
(`rot`, `trans`), each actuator, X5 link and bracket its element, and the end-effector an `<end-effector>` (type
X5Parallel where it is HEBI's gripper, else Custom with its mass, centre of mass, inertia and tip frame). The HEBI
type of a module is recognised from its data, not its name: an actuator by its output height and peak torque, a link
by its transform (which fixes extension and twist), a bracket by its output transform. Where the mass, centre of mass
or inertia differ from the library part, HRDF's override attributes carry the module's own values. HRDF has no joint
limits and no collision geometry; those stay behind."""
from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from .. import hebi
from ..arrangement import Arrangement
from ..module import Module
from .mapping import TOL, same_data, x5_parallel
from .read import ACTUATOR_TYPES, BRACKET_TYPES

# end-effector elements and the robot description arrived in 1.2.0; nothing this writer uses is newer
WRITE_VERSION = "1.2.0"


def _num(x: float) -> str:
    x = float(x)
    if abs(x) < 1e-15:
        return "0"
    s = repr(x)
    return s[:-2] if s.endswith(".0") else s


def _angle(t: float) -> str:
    """Multiples of pi/2 written as formulas, which HRDF readers evaluate exactly as typed."""
    for k in range(-4, 5):
        if abs(t - k * math.pi / 2) < 1e-12:
            return {0: "0", 1: "pi/2", -1: "-pi/2", 2: "pi", -2: "-pi", 3: "3*pi/2", -3: "-3*pi/2", 4: "2*pi",
                    -4: "-2*pi"}[k]
    return _num(t)


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _rot(R) -> str:
    return " ".join(_num(x) for x in np.asarray(R).reshape(-1))


def _override_attrs(m: Module, library: Module) -> dict:
    """Overrides for what differs from the library part (mass, centre of mass, inertia in input-frame axes)."""
    out = {}
    if abs(m.mass - library.mass) > TOL:
        out["mass"] = _num(m.mass)
    if not np.allclose(m.com, library.com, atol=TOL):
        out["com_trans"] = _vec(m.com)
    if not np.allclose(m.inertia, library.inertia, atol=TOL):
        for key, v in zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), m.inertia):
            out[key] = _num(v)
    return out


def _not_hebi(m: Module, why: str) -> ValueError:
    return ValueError(f"module {m.name!r} ({m.kind}) is not a HEBI X-series part: {why}. HRDF export takes "
                      "arrangements of HEBI modules (hebi-11, hebi-16-torque, sets imported from HRDF)")


def hebi_element(m: Module) -> tuple[str, dict]:
    """The HRDF element (tag, attributes) of one non-base module, recognised from its transform and data."""
    T = m.transform.matrix
    if m.kind == "actuator":
        candidates = [t for t in ACTUATOR_TYPES
                      if np.allclose(T, hebi.actuator("x", t).transform.matrix, atol=TOL)]
        if not candidates:
            raise _not_hebi(m, f"its output frame (translation {_vec(T[:3, 3])} m) is neither an X5's (0.03105 m "
                               "along z) nor an X8's (0.0451 m along z)")
        exact = [t for t in candidates if same_data(m, hebi.actuator("x", t))]
        if exact:
            return "actuator", {"type": exact[0]}
        by_torque = [t for t in candidates if abs(hebi.actuator("x", t).joint.peak_torque - m.joint.peak_torque) < 1e-9]
        if not by_torque:
            raise _not_hebi(m, f"its housing is an {candidates[0][:2]} but its peak torque {m.joint.peak_torque:g} Nm "
                               f"matches none of {', '.join(candidates)}")
        t = by_torque[0]
        return "actuator", {"type": t, **_override_attrs(m, hebi.actuator("x", t))}
    if m.kind == "link":
        twist = math.atan2(T[2, 1], T[1, 1])
        e = T[0, 3]
        lib = hebi.x5_link("x", e, twist)
        if not np.allclose(T, lib.transform.matrix, atol=TOL):
            raise _not_hebi(m, "its transform is not an X5 link's (output at (e, -d sin t, d (1 + cos t)) with "
                               "d = 0.02 m, rotated Rx(t))")
        return "link", {"type": "X5", "extension": _num(e), "twist": _angle(twist), **_override_attrs(m, lib)}
    if m.kind == "bracket":
        for t in BRACKET_TYPES:
            lib = hebi.bracket("x", t)
            if np.allclose(T, lib.transform.matrix, atol=TOL):
                return "bracket", {"type": t, **_override_attrs(m, lib)}
        raise _not_hebi(m, "its output transform matches none of the X5 brackets")
    if m.kind == "end_effector":
        if same_data(m, x5_parallel()):
            return "end-effector", {"type": "X5Parallel"}
        attrs = {"type": "Custom"}
        if not np.allclose(T[:3, :3], np.eye(3), atol=1e-15):
            attrs["output_rot"] = _rot(T[:3, :3])
        if np.any(np.abs(T[:3, 3]) > 0):
            attrs["output_trans"] = _vec(T[:3, 3])
        massless = Module("x", "end_effector", ("x",), None)
        attrs.update(_override_attrs(m, massless))
        return "end-effector", attrs
    raise _not_hebi(m, f"a {m.kind} can only start the chain")


def export_hrdf(arrangement: Arrangement, description: str | None = None) -> str:
    """The arrangement as an HRDF document (string). Refuses modules that are not HEBI X-series parts, by name."""
    mods = arrangement.modules
    if not mods or mods[0].kind != "base":
        raise ValueError("an arrangement to export starts with a base mount")
    if not arrangement.complete:
        raise ValueError(f"the arrangement must end with an end-effector: {arrangement}")
    base = mods[0]
    if base.mass > 0:
        raise _not_hebi(base, f"it has mass ({base.mass:g} kg); HRDF's base frame is massless")
    elements = [hebi_element(m) for m in mods[1:]]
    B = base.transform.matrix
    robot = {"version": WRITE_VERSION}
    if not np.allclose(B[:3, :3], np.eye(3), atol=1e-15):
        robot["rot"] = _rot(B[:3, :3])
    if np.any(np.abs(B[:3, 3]) > 0):
        robot["trans"] = _vec(B[:3, 3])
    robot["description"] = description if description is not None else \
        f"modsyn arrangement ({arrangement.module_set.name}): {arrangement}"

    def tag(name, attrs):
        return f"<{name}" + "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items()) + "/>"

    lines = ['<?xml version="1.0" encoding="UTF-8"?>', tag("robot", robot)[:-2] + ">"]
    lines += [f"  {tag(n, a)}" for n, a in elements]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
