"""Reading HRDF files: the XML, the `<include>`s it names, and the element and attribute vocabulary of FORMAT.md.
What modsyn cannot model as HEBI X-series parts (rigid-body, joint, trees, unknown elements or attributes) is
refused here, with the file and element named."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .formula import parse_rotation, parse_translation

VERSIONS = ("1.0.0", "1.1.0", "1.2.0", "1.3.0", "1.4.0", "1.5.0", "1.6.0")

# element types, and those HRDF defines but the hardware reference has no facts for
ACTUATOR_TYPES = ("X5-1", "X5-4", "X5-9", "X8-3", "X8-9", "X8-16")
OTHER_ACTUATOR_TYPES = ("R8-3", "R8-9", "R8-16", "T5-1", "T5-4", "T5-9", "T8-3", "T8-9", "T8-16", "T25-8", "T25-20",
                        "T25-40")
LINK_TYPES = ("X5",)
OTHER_LINK_TYPES = ("R8", "RT25", "RT25-R8")
BRACKET_TYPES = ("X5LightLeft", "X5LightRight", "X5HeavyLeftInside", "X5HeavyLeftOutside", "X5HeavyRightInside",
                 "X5HeavyRightOutside")
END_EFFECTOR_TYPES = ("Custom", "X5Parallel")
OTHER_END_EFFECTOR_TYPES = ("R8Parallel",)

OVERRIDES = ("mass", "mass_offset", "com_rot", "com_trans", "com_trans_offset", "ixx", "iyy", "izz", "ixy", "ixz",
             "iyz")
ATTRIBUTES = {
    "actuator": ("type", "tag") + OVERRIDES,
    "link": ("type", "extension", "twist", "input", "output", "tag") + OVERRIDES,
    "bracket": ("type", "tag") + OVERRIDES,
    "end-effector": ("type", "output_rot", "output_trans", "tag") + OVERRIDES,
}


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
        text = path.read_bytes().decode("utf-8")
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not UTF-8 text (byte {e.start}), which is what modsyn reads HRDF as") from None
    # some published HRDF files put comments before the XML declaration, which XML forbids; once the text is
    # decoded, the declaration (version, encoding) carries nothing the parser needs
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


def check_interfaces(robot: HrdfRobot) -> None:
    for prev, cur in zip(robot.elements, robot.elements[1:]):
        out, inp = _interfaces(prev)[1], _interfaces(cur)[0]
        if out is None or inp is None:
            continue
        if out[:-2] != inp[:-2] or out[-1] == inp[-1]:
            raise ValueError(f"{cur.where}: cannot follow the {prev.tag} before it: HRDF interfaces {out} -> {inp} "
                             "are not compatible (same type, opposite polarity)")
