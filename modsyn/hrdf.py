"""HRDF, the HEBI Robot Description Format (HebiRobotics/hebi-hrdf, FORMAT.md v1.6.0): export and import.

Export writes an arrangement of HEBI X-series modules as an HRDF chain: the base mount becomes the `<robot>` base
frame (`rot`, `trans`), each actuator, X5 link and bracket its element, and the end-effector an `<end-effector>`
(type X5Parallel where it is HEBI's gripper, else Custom with its mass, centre of mass, inertia and tip frame). The
HEBI type of a module is recognised from its data, not its name: an actuator by its output height and peak torque, a
link by its transform (which fixes extension and twist), a bracket by its output transform. Where the mass, centre of
mass or inertia differ from the library part, HRDF's override attributes carry the module's own values. HRDF has no
joint limits and no collision geometry; those stay behind.

Import reads the actuator, link, bracket and end-effector elements of one or more HRDF files (a user's kit) and
builds every distinct element with the `modsyn.hebi` builders, so its frames follow the same reference rules as the
built-in catalogues; the set also gets the three standard base mounts, each file's own base frame where it is not one
of them, and the 0.1 kg tool. Elements HRDF defines but modsyn cannot model as HEBI X-series parts (rigid-body,
joint, R-/T-series types, inline links, trees) are refused with the file and element named.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable
from xml.sax.saxutils import quoteattr

import numpy as np

from . import hebi
from .arrangement import Arrangement
from .module import Module, Origin, matrix_rpy
from .moduleset import N_MAX, ModuleSet, hardware_checks

VERSIONS = ("1.0.0", "1.1.0", "1.2.0", "1.3.0", "1.4.0", "1.5.0", "1.6.0")
# end-effector elements and the robot description arrived in 1.2.0; nothing this writer uses is newer
WRITE_VERSION = "1.2.0"

ACTUATOR_TYPES = ("X5-1", "X5-4", "X5-9", "X8-3", "X8-9", "X8-16")
OTHER_ACTUATOR_TYPES = ("R8-3", "R8-9", "R8-16", "T5-1", "T5-4", "T5-9", "T8-3", "T8-9", "T8-16", "T25-8", "T25-20",
                        "T25-40")
LINK_TYPES = ("X5",)
OTHER_LINK_TYPES = ("R8", "RT25", "RT25-R8")
BRACKET_TYPES = ("X5LightLeft", "X5LightRight", "X5HeavyLeftInside", "X5HeavyLeftOutside", "X5HeavyRightInside",
                 "X5HeavyRightOutside")
END_EFFECTOR_TYPES = ("Custom", "X5Parallel")
OTHER_END_EFFECTOR_TYPES = ("R8Parallel",)

# X5Parallel: mass and tip from the reference; the reference gives no centre of mass or inertia, so the gripper is
# modelled as the `tool` builder's uniform cylinder of that mass and length (an assumption, dynamics only).
X5_PARALLEL = {"mass": 0.2464, "length": 0.095, "radius": 0.03}

OVERRIDES = ("mass", "mass_offset", "com_rot", "com_trans", "com_trans_offset", "ixx", "iyy", "izz", "ixy", "ixz",
             "iyz")
ATTRIBUTES = {
    "actuator": ("type", "tag") + OVERRIDES,
    "link": ("type", "extension", "twist", "input", "output", "tag") + OVERRIDES,
    "bracket": ("type", "tag") + OVERRIDES,
    "end-effector": ("type", "output_rot", "output_trans", "tag") + OVERRIDES,
}
TOL = 1e-9



# -- HRDF value types ------------------------------------------------------------------------------------------------
_TOKEN = re.compile(r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<pi>pi)|(?P<op>[-+*/()]))")


def parse_formula(text: str, what: str = "value") -> float:
    """An HRDF floating point formula: numbers, the constant `pi`, + - * / and parentheses."""
    tokens, pos, s = [], 0, str(text)
    while pos < len(s):
        if s[pos:].strip() == "":
            break
        m = _TOKEN.match(s, pos)
        if not m:
            raise ValueError(f"{what}: cannot read {s!r} as a formula (at {s[pos:].strip()!r})")
        if m.group("num") is not None:
            tokens.append(("num", float(m.group("num"))))
        elif m.group("pi") is not None:
            tokens.append(("num", math.pi))
        else:
            tokens.append(("op", m.group("op")))
        pos = m.end()
    k = 0

    def peek():
        return tokens[k] if k < len(tokens) else ("end", None)

    def take():
        nonlocal k
        k += 1
        return tokens[k - 1]

    def expr():
        v = term()
        while peek() in (("op", "+"), ("op", "-")):
            v = v + term() if take()[1] == "+" else v - term()
        return v

    def term():
        v = factor()
        while peek() in (("op", "*"), ("op", "/")):
            if take()[1] == "*":
                v *= factor()
            else:
                d = factor()
                if d == 0:
                    raise ValueError(f"{what}: division by zero in {s!r}")
                v /= d
        return v

    def factor():
        t = take() if k < len(tokens) else ("end", None)
        if t == ("op", "-"):
            return -factor()
        if t == ("op", "+"):
            return factor()
        if t[0] == "num":
            return t[1]
        if t == ("op", "("):
            v = expr()
            if peek() != ("op", ")"):
                raise ValueError(f"{what}: unbalanced parentheses in {s!r}")
            take()
            return v
        raise ValueError(f"{what}: cannot read {s!r} as a formula")

    if not tokens:
        raise ValueError(f"{what}: empty value")
    value = expr()
    if k != len(tokens):
        raise ValueError(f"{what}: cannot read {s!r} as a formula (unexpected {tokens[k][1]!r})")
    if not math.isfinite(value):
        raise ValueError(f"{what}: {s!r} is not finite")
    return float(value)


def _axis_rotation(axis: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def parse_rotation(text: str, what: str = "rotation") -> np.ndarray:
    """An HRDF rotation matrix: nine row-major numbers, or a product of Rx(f), Ry(f), Rz(f) terms."""
    s = str(text).strip()
    if s.startswith("R"):
        R, pos = np.eye(3), 0
        while True:
            m = re.compile(r"\s*R([xyz])\s*\(").match(s, pos)
            if not m:
                raise ValueError(f"{what}: cannot read {s!r} (expected Rx(...), Ry(...) or Rz(...))")
            depth, end = 1, m.end()
            while end < len(s) and depth:
                depth += {"(": 1, ")": -1}.get(s[end], 0)
                end += 1
            if depth:
                raise ValueError(f"{what}: unbalanced parentheses in {s!r}")
            R = R @ _axis_rotation(m.group(1), parse_formula(s[m.end():end - 1], what))
            rest = s[end:].strip()
            if not rest:
                return R
            if not rest.startswith("*"):
                raise ValueError(f"{what}: rotation terms are joined by '*', got {rest!r}")
            pos = s.index("*", end) + 1
    parts = s.split()
    if len(parts) != 9:
        raise ValueError(f"{what}: expected 9 numbers (row-major) or Rx/Ry/Rz terms, got {s!r}")
    R = np.array([parse_formula(p, what) for p in parts]).reshape(3, 3)
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"{what}: {s!r} is not a rotation matrix")
    return R


def parse_translation(text: str, what: str = "translation") -> np.ndarray:
    parts = str(text).split()
    if len(parts) != 3:
        raise ValueError(f"{what}: expected 3 numbers x y z, got {text!r}")
    return np.array([parse_formula(p, what) for p in parts])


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


# -- reading files ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HrdfElement:
    tag: str                 # actuator | link | bracket | end-effector
    attrs: dict
    where: str               # "FILE: element K <tag>", for messages


@dataclass(frozen=True)
class HrdfRobot:
    path: Path
    version: str
    base: np.ndarray         # 4x4, the robot element's rot and trans
    description: str
    elements: tuple[HrdfElement, ...]


def _parse_xml(path: Path) -> ET.Element:
    try:
        text = path.read_text()
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror})") from None
    # some published HRDF files put comments before the XML declaration, which XML forbids; the declaration
    # carries nothing a str parser needs
    text = re.sub(r"<\?xml[^>]*\?>", "", text)
    try:
        return ET.fromstring(text)
    except ET.ParseError as e:
        raise ValueError(f"{path}: not well-formed XML ({e})") from None


def read_hrdf(path: str | Path) -> HrdfRobot:
    """Parse an HRDF file into its chain of elements (includes resolved), refusing what modsyn cannot model."""
    path = Path(path)
    root = _parse_xml(path)
    if root.tag != "robot":
        raise ValueError(f"{path}: the root element is <{root.tag}>, expected <robot>")
    unknown = set(root.attrib) - {"version", "rot", "trans", "description"}
    if unknown:
        raise ValueError(f"{path}: <robot> has unknown attribute(s) {', '.join(sorted(unknown))}")
    version = root.get("version", "1.0.0")
    if version not in VERSIONS:
        raise ValueError(f"{path}: HRDF version {version!r} is not supported (supported: {', '.join(VERSIONS)})")
    base = np.eye(4)
    if "rot" in root.attrib:
        base[:3, :3] = parse_rotation(root.get("rot"), f"{path}: <robot rot>")
    if "trans" in root.attrib:
        base[:3, 3] = parse_translation(root.get("trans"), f"{path}: <robot trans>")
    elements: list[HrdfElement] = []
    _collect(root, path, version, elements, (path.resolve(),))
    for k, el in enumerate(elements[:-1]):
        if el.tag == "end-effector":
            raise ValueError(f"{el.where}: an end-effector ends the chain, but {len(elements) - k - 1} element(s) "
                             "follow it")
    return HrdfRobot(path, version, base, root.get("description", ""), tuple(elements))


def _collect(root: ET.Element, path: Path, version: str, out: list, stack: tuple) -> None:
    for k, child in enumerate(root, 1):
        where = f"{path.name}: element {k} <{child.tag}>"
        if child.tag == "include":
            inc = child.get("path")
            if not inc:
                raise ValueError(f"{where}: needs a path attribute")
            if Path(inc).is_absolute():
                raise ValueError(f"{where}: include paths are relative to the including file, got {inc!r}")
            target = (path.parent / inc)
            if target.resolve() in stack:
                raise ValueError(f"{where}: {inc} includes itself (directly or through other files)")
            sub = _parse_xml(target)
            if sub.tag != "robot":
                raise ValueError(f"{target}: the root element is <{sub.tag}>, expected <robot>")
            if sub.get("version", "1.0.0") != version:
                raise ValueError(f"{where}: included {inc} is HRDF {sub.get('version', '1.0.0')}, the including file "
                                 f"{version}; HRDF requires the same version")
            _collect(sub, target, version, out, stack + (target.resolve(),))
            continue
        if child.tag in ("rigid-body", "joint"):
            raise ValueError(f"{where}: not supported: modsyn imports HEBI X-series parts (actuator, link, bracket, "
                             f"end-effector); a <{child.tag}> has no catalogue module to become")
        if child.tag not in ATTRIBUTES:
            raise ValueError(f"{where}: unknown element (element names are case sensitive)")
        if len(child):
            raise ValueError(f"{where}: has child elements (<{child[0].tag}>): tree-shaped robots are not serial "
                             "chains")
        unknown = set(child.attrib) - set(ATTRIBUTES[child.tag])
        if unknown:
            raise ValueError(f"{where}: unknown attribute(s) {', '.join(sorted(unknown))}")
        for a, b in (("mass", "mass_offset"), ("com_trans", "com_trans_offset")):
            if a in child.attrib and b in child.attrib:
                raise ValueError(f"{where}: {a} and {b} together are ill-formed HRDF")
        out.append(HrdfElement(child.tag, dict(child.attrib), where))


# -- elements to modules ---------------------------------------------------------------------------------------------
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
    hp = hebi
    m = hp.tool(name, X5_PARALLEL["mass"], X5_PARALLEL["length"], X5_PARALLEL["radius"])
    # its input interface (X-AO-B) mates with an actuator output only, not with a link or bracket
    return dataclasses.replace(m, inputs=(hp.FLANGE,),
                               description=f"HEBI X5Parallel gripper, {X5_PARALLEL['mass']} kg, tip "
                                           f"{X5_PARALLEL['length']} m along z (COM and inertia assumed)")


def element_module(el: HrdfElement) -> Module:
    """The catalogue module of one HRDF element, named as the built-in catalogues name their parts."""
    hp, a, where = hebi, el.attrs, el.where
    if el.tag == "actuator":
        if "type" not in a:
            raise ValueError(f"{where}: needs a type")
        t = _enum(a["type"], ACTUATOR_TYPES, OTHER_ACTUATOR_TYPES, where,
                  "the hardware reference has facts for the X-series only")
        m = hp.actuator(t, t)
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
        m = hp.x5_link(link_name(e, t), e, t)
    elif el.tag == "bracket":
        if "type" not in a:
            raise ValueError(f"{where}: needs a type")
        t = _enum(a["type"], BRACKET_TYPES, tuple(b.replace("X5", p) for b in BRACKET_TYPES for p in ("R8", "RT25")),
                  where, "the hardware reference has facts for X5 brackets only")
        m = hp.bracket(bracket_name(t), t)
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
            m = Module("end-effector", "end_effector", (hp.FLANGE, hp.LINK_END), None,
                       Origin(tuple(T[:3, 3]), matrix_rpy(T[:3, :3])),
                       description="HRDF Custom end-effector")
    m = _apply_overrides(m, a, where)
    if el.tag == "end-effector" and t == "Custom":
        tool = hp.tool()
        if _same_data(m, tool):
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


def _data_key(m: Module) -> str:
    d = m.to_dict()
    for k in ("name", "description"):
        d.pop(k, None)
    return json.dumps(_rounded(d), sort_keys=True)


def _same_data(a: Module, b: Module) -> bool:
    """Same kinematics and inertia (connector names and collision shapes aside)."""
    return (a.kind == b.kind and np.allclose(a.transform.matrix, b.transform.matrix, atol=TOL)
            and abs(a.mass - b.mass) <= TOL and np.allclose(a.com, b.com, atol=TOL)
            and np.allclose(a.inertia, b.inertia, atol=TOL))


# -- interface rules (FORMAT.md "Interface types") ---------------------------------------------------------------------
def _interfaces(el: HrdfElement) -> tuple[str | None, str | None]:
    """(input, output) interface of an element; None is HRDF's "any" / "none"."""
    if el.tag == "actuator":
        return "X-AH-A", "X-AO-A"
    if el.tag in ("link", "bracket"):
        return "X-AO-B", "X-AH-B"
    if el.attrs.get("type", "custom").lower() == "x5parallel":
        return "X-AO-B", None
    return None, None


def _check_interfaces(robot: HrdfRobot) -> None:
    for prev, cur in zip(robot.elements, robot.elements[1:]):
        out, inp = _interfaces(prev)[1], _interfaces(cur)[0]
        if out is None or inp is None:
            continue
        if out[:-2] != inp[:-2] or out[-1] == inp[-1]:
            raise ValueError(f"{cur.where}: cannot follow the {prev.tag} before it: HRDF interfaces {out} -> {inp} "
                             "are not compatible (same type, opposite polarity)")


# -- import ------------------------------------------------------------------------------------------------------------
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
    hp = hebi
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("no HRDF files given")
    robots = [read_hrdf(p) for p in paths]
    bases = [m for m in hp.hebi_11().modules if m.kind == "base"]
    found: dict[str, Module] = {}      # data key -> module
    names: dict[str, int] = {}         # base name -> count, for variants of one part
    by_name: dict[str, Module] = {m.name: m for m in bases}
    chains = []

    def add(m: Module) -> str:
        key = _data_key(m)
        for known in list(bases) + list(found.values()):
            if _data_key(known) == key:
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
        _check_interfaces(robot)
        chain = []
        base = next((b for b in bases if np.allclose(b.transform.matrix, robot.base, atol=TOL)), None)
        if base is None:
            R, t = robot.base[:3, :3], robot.base[:3, 3]
            stem, k = f"base-{_safe(robot.path.stem)}", 1
            while (f"{stem}-{k}" if k > 1 else stem) in by_name:
                k += 1
            base = Module(f"{stem}-{k}" if k > 1 else stem, "base", (), hp.MOUNT, Origin(tuple(t), matrix_rpy(R)),
                          description=f"the base frame of {robot.path.name}")
            bases.append(base)
            by_name[base.name] = base
        chain.append(base.name)
        for el in robot.elements:
            chain.append(add(element_module(el)))
        if not robot.elements or robot.elements[-1].tag != "end-effector":
            # HRDF puts an implicit end-effector frame at the end of a chain without one
            chain.append(add(Module("end-effector", "end_effector", (hp.FLANGE, hp.LINK_END), None,
                                    description="HRDF Custom end-effector (massless)")))
        chains.append(tuple(chain))

    tool = hp.tool()
    mods = list(found.values())
    order = ("actuator", "link", "bracket", "end_effector")
    ordered = bases + [m for kind in order for m in mods if m.kind == kind]
    if not any(_data_key(m) == _data_key(tool) for m in ordered):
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


# -- export ------------------------------------------------------------------------------------------------------------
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
    hp = hebi
    T = m.transform.matrix
    if m.kind == "actuator":
        candidates = [t for t in ACTUATOR_TYPES
                      if np.allclose(T, hp.actuator("x", t).transform.matrix, atol=TOL)]
        if not candidates:
            raise _not_hebi(m, f"its output frame (translation {_vec(T[:3, 3])} m) is neither an X5's (0.03105 m "
                               "along z) nor an X8's (0.0451 m along z)")
        exact = [t for t in candidates if _same_data(m, hp.actuator("x", t))]
        if exact:
            return "actuator", {"type": exact[0]}
        by_torque = [t for t in candidates if abs(hp.actuator("x", t).joint.peak_torque - m.joint.peak_torque) < 1e-9]
        if not by_torque:
            raise _not_hebi(m, f"its housing is an {candidates[0][:2]} but its peak torque {m.joint.peak_torque:g} Nm "
                               f"matches none of {', '.join(candidates)}")
        t = by_torque[0]
        return "actuator", {"type": t, **_override_attrs(m, hp.actuator("x", t))}
    if m.kind == "link":
        twist = math.atan2(T[2, 1], T[1, 1])
        e = T[0, 3]
        lib = hp.x5_link("x", e, twist)
        if not np.allclose(T, lib.transform.matrix, atol=TOL):
            raise _not_hebi(m, "its transform is not an X5 link's (output at (e, -d sin t, d (1 + cos t)) with "
                               "d = 0.02 m, rotated Rx(t))")
        return "link", {"type": "X5", "extension": _num(e), "twist": _angle(twist), **_override_attrs(m, lib)}
    if m.kind == "bracket":
        for t in BRACKET_TYPES:
            lib = hp.bracket("x", t)
            if np.allclose(T, lib.transform.matrix, atol=TOL):
                return "bracket", {"type": t, **_override_attrs(m, lib)}
        raise _not_hebi(m, "its output transform matches none of the X5 brackets")
    if m.kind == "end_effector":
        if _same_data(m, x5_parallel()):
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
