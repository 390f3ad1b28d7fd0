"""HRDF export and import: arrangements survive export -> import unchanged (kinematics and inertia), HEBI's published
A-2085-06 arm comes in with the mass and tip pose worked out by hand from the hardware reference, and what modsyn
cannot model is refused by name."""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, Module, ModuleSet, Origin, Joint, Robot
from modsyn.arrangement import random_arrangement
from modsyn.chain import Chain
from modsyn.cli import main
from modsyn.hrdf import export_hrdf, import_hrdf, parse_formula, parse_rotation, read_hrdf

FIXTURES = Path(__file__).parent / "fixtures"

# -- numbers typed from reference/hebi-x-series.md --------------------------------------------------------------------
MASS = {"X5-1": 0.315, "X5-4": 0.335, "X5-9": 0.360, "X8-3": 0.460, "X8-9": 0.480, "X8-16": 0.500,
        "X5LightRight": 0.100, "X5HeavyRightOutside": 0.215, "X5Parallel": 0.2464}
X5_H, X8_H, D = 0.03105, 0.0451, 0.02
LIBHEBI_A2085_06 = 3.724


def link_mass(e):
    return 0.4 * e + 0.199


def Tz(z):
    T = np.eye(4)
    T[2, 3] = z
    return T


def Txyz(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def Rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def write(tmp_path, text, name="robot.hrdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


def robot_xml(body, version="1.2.0", attrs=""):
    return f'<?xml version="1.0"?>\n<robot version="{version}"{attrs}>\n{body}\n</robot>\n'


# -- round trip -------------------------------------------------------------------------------------------------------
def test_round_trip_keeps_kinematics_and_inertia(hebi16, tmp_path):
    rng = np.random.default_rng(7)
    arrangements = [random_arrangement(hebi16, rng) for _ in range(20)]
    arrangements += [random_arrangement(hebi16, rng, n_joints=7) for _ in range(4)]
    for k, a in enumerate(arrangements):
        path = write(tmp_path, export_hrdf(a), f"arm{k}.hrdf")
        imp = import_hrdf([path], "round-trip")
        b = imp.arrangements[0]
        assert b is not None, imp.problems[0]
        # the built-in catalogues name parts as the importer does, so the arm comes back module for module
        assert b.names == a.names
        ca, cb = Chain.of(a), Chain.of(b)
        for q in rng.uniform(-math.pi, math.pi, (5, a.n_joints)):
            assert np.abs(ca.fk(q) - cb.fk(q)).max() < 1e-9
        assert b.mass == pytest.approx(a.mass, abs=1e-12)
        for ma, mb in zip(a.modules, b.modules):
            assert mb.mass == pytest.approx(ma.mass, abs=1e-12)
            assert np.allclose(mb.com, ma.com, atol=1e-12) and np.allclose(mb.inertia, ma.inertia, atol=1e-12)
            assert (mb.joint is None) == (ma.joint is None)
            if ma.joint:
                assert mb.joint.peak_torque == ma.joint.peak_torque


def test_round_trip_of_overridden_parts(tmp_path):
    """HRDF's mass/COM/inertia overrides come in as distinct modules and go out as overrides again."""
    src = write(tmp_path, robot_xml(
        '  <actuator type="X5-9"/>\n  <link type="X5" extension="0.3" twist="pi/2"/>\n'
        '  <actuator type="x5-9" mass_offset="0.2" com_trans_offset="0 0 0.01"/>\n'
        '  <bracket type="X5LightRight" mass="0.15" ixx="1e-4" iyy="2e-4" izz="3e-4"/>\n'
        '  <actuator type="X5-4"/>\n'
        '  <end-effector type="Custom" mass="0.3" com_trans="0 0 0.04" output_trans="0 0.01 0.12" '
        'output_rot="Rx(pi/2)"/>'))
    with pytest.warns(UserWarning, match="x5-9"):  # HRDF enums are case-insensitive, with a warning
        imp = import_hrdf([src], "kit")
    a = imp.arrangements[0]
    assert a.names == ("base-up", "X5-9", "link-0.30-twist", "X5-9-2", "bracket-light-right", "X5-4",
                       "end-effector")
    heavy = a.module_set["X5-9-2"]
    assert heavy.mass == pytest.approx(MASS["X5-9"] + 0.2)
    assert heavy.com[2] == pytest.approx(0.0165 + 0.01)
    assert a.module_set["bracket-light-right"].mass == pytest.approx(0.15)
    assert a.module_set["bracket-light-right"].inertia[:3] == pytest.approx((1e-4, 2e-4, 3e-4))
    text = export_hrdf(a)
    assert 'type="X5-9" mass="0.56"' in text
    back = import_hrdf([write(tmp_path, text, "again.hrdf")], "kit").arrangements[0]
    assert back.names == a.names
    for q in np.random.default_rng(1).uniform(-3, 3, (4, a.n_joints)):
        assert np.abs(Chain.of(a).fk(q) - Chain.of(back).fk(q)).max() < 1e-9
    assert back.mass == pytest.approx(a.mass, abs=1e-12)


# -- HEBI's A-2085-06 -------------------------------------------------------------------------------------------------
def a2085_hand(q):
    """The arm's tip pose as the product of the reference's frames, element by element (base at the world origin):
    actuator = translate z by its output height, then the joint Rz(q); X5 link (e = 0.325, twist pi) = translate
    (e, -d sin t, d (1 + cos t)) = (0.325, 0, 0), then Rx(pi); brackets = their output translation, then Rx(+pi/2)."""
    q1, q2, q3, q4, q5, q6 = q
    return (Tz(X8_H) @ Rz(q1)                                   # X8-9
            @ Txyz(0, -0.0375, 0.055) @ Rx(math.pi / 2)          # X5HeavyRightOutside
            @ Tz(X8_H) @ Rz(q2)                                  # X8-16
            @ Txyz(0.325, 0, 0) @ Rx(math.pi)                    # X5 link 0.325, twist pi
            @ Tz(X8_H) @ Rz(q3)                                  # X8-9
            @ Txyz(0.325, 0, 0) @ Rx(math.pi)                    # X5 link 0.325, twist pi
            @ Tz(X5_H) @ Rz(q4)                                  # X5-1
            @ Txyz(0, -0.043, 0.040) @ Rx(math.pi / 2)           # X5LightRight
            @ Tz(X5_H) @ Rz(q5)                                  # X5-1
            @ Txyz(0, -0.043, 0.040) @ Rx(math.pi / 2)           # X5LightRight
            @ Tz(X5_H) @ Rz(q6))                                 # X5-1


def test_a2085_06_mass_and_tip_pose():
    imp = import_hrdf([FIXTURES / "A-2085-06.hrdf", FIXTURES / "A-2085-06G.hrdf"], "a2085")
    arm, gripped = imp.arrangements
    assert arm is not None and gripped is not None, imp.problems
    assert arm.names == ("base-up", "X8-9", "bracket-heavy-right-outside", "X8-16", "link-0.325-twist-180deg",
                         "X8-9", "link-0.325-twist-180deg", "X5-1", "bracket-light-right", "X5-1",
                         "bracket-light-right", "X5-1", "end-effector")
    assert gripped.names == arm.names[:-1] + ("X5Parallel",)

    # HEBI's published A-2085-06 has X5-1 wrist actuators (not X5-9/X5-4/X5-4, which would give 3.563 kg). The arm
    # alone, by the reference's masses: 0.48 + 0.215 + 0.5 + 0.329 + 0.48 + 0.329 + 3 x 0.315 + 2 x 0.1 = 3.478 kg.
    arm_mass = (2 * MASS["X8-9"] + MASS["X8-16"] + MASS["X5HeavyRightOutside"] + 2 * link_mass(0.325)
                + 3 * MASS["X5-1"] + 2 * MASS["X5LightRight"])
    assert arm_mass == pytest.approx(3.478, abs=1e-9)
    assert arm.mass == pytest.approx(arm_mass, abs=1e-9)
    assert Chain.of(arm).total_mass == pytest.approx(arm_mass, abs=1e-9)
    # libhebi's 3.724 kg is this arm with its X5Parallel gripper (0.2464 kg): 3.478 + 0.2464 = 3.7244
    assert gripped.mass == pytest.approx(arm_mass + MASS["X5Parallel"], abs=1e-9)
    assert gripped.mass == pytest.approx(LIBHEBI_A2085_06, abs=5e-4)

    # tip at zero angles, frame by frame: (0,0,0.0451) -> bracket (0,-0.0375,0.1001), turned Rx(pi/2) so z is -y ->
    # X8-16 (0,-0.0826,0.1001) -> link +0.325 x, Rx(pi) more (z is +y) -> X8-9 (0.325,-0.0375,0.1001) -> link
    # (0.65,-0.0375,0.1001), z is -y -> X5-1 (0.65,-0.06855,0.1001) -> light bracket (0,-0.04,-0.043) in world,
    # z is -z -> X5-1 (0.65,-0.10855,0.02605) -> light bracket (0,+0.043,-0.04), z is +y -> X5-1 (0.65,-0.0345,-0.01395)
    zero = np.zeros(6)
    R_zero = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0.0]])      # Rx(-pi/2)
    for a, p in ((arm, (0.65, -0.0345, -0.01395)), (gripped, (0.65, -0.0345 + 0.095, -0.01395))):
        T = Chain.of(a).fk(zero)
        assert np.abs(T[:3, 3] - p).max() < 1e-12
        assert np.abs(T[:3, :3] - R_zero).max() < 1e-12
        assert np.abs(Robot(a).fk(zero) - T).max() < 1e-12
    # base joint a quarter turn: everything turns about the world z axis, (x, y) -> (-y, x)
    T = Chain.of(arm).fk([math.pi / 2, 0, 0, 0, 0, 0])
    assert np.abs(T[:3, 3] - (0.0345, 0.65, -0.01395)).max() < 1e-12
    assert np.abs(T[:3, :3] - Rz(math.pi / 2)[:3, :3] @ R_zero).max() < 1e-12
    # any configuration: the hand-written frame product
    q = np.array([0.4, -1.1, 2.0, -0.7, 1.3, 0.25])
    assert np.abs(Chain.of(arm).fk(q) - a2085_hand(q)).max() < 1e-12
    assert np.abs(Chain.of(gripped).fk(q) - a2085_hand(q) @ Tz(0.095)).max() < 1e-12


def test_a2085_06_exports_as_published():
    arm = import_hrdf([FIXTURES / "A-2085-06G.hrdf"], "a2085").arrangements[0]
    root = read_hrdf(FIXTURES / "A-2085-06G.hrdf")
    out = ET.fromstring(export_hrdf(arm).split("\n", 1)[1])
    assert out.get("version") == "1.2.0" and "rot" not in out.attrib and "trans" not in out.attrib
    got = [(e.tag, e.get("type"), e.get("extension"), e.get("twist")) for e in out]
    want = [(e.tag, e.attrs.get("type"), e.attrs.get("extension"), e.attrs.get("twist")) for e in root.elements]
    assert got == want


# -- CLI --------------------------------------------------------------------------------------------------------------
def test_cli_export_and_kit_import(hebi11, tmp_path):
    arrangement = "base-side > X5-9 > link-0.50-twist > X5-9 > bracket-heavy-right-outside > X5-9 > tool"
    a = Arrangement.parse(hebi11, arrangement)
    res = tmp_path / "result"
    res.mkdir()
    (res / "result.json").write_text(json.dumps({"module_set": "hebi-11", "arrangement": list(a.names)}))
    out = tmp_path / "arm.hrdf"
    r = CliRunner().invoke(main, ["export", "hrdf", str(res), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert 'type="X5HeavyRightOutside"' in out.read_text()

    kit = tmp_path / "kit.json"
    r = CliRunner().invoke(main, ["sets", "from-hrdf", str(out), str(FIXTURES / "A-2085-06G.hrdf"),
                                  "--name", "my-kit", "--out", str(kit)])
    assert r.exit_code == 0, r.output
    ms = ModuleSet.load(kit)
    assert ms.name == "my-kit"
    assert {"base-up", "base-side", "base-down", "X5-9", "X8-9", "X8-16", "X5-1", "link-0.50-twist", "tool",
            "X5Parallel"} <= set(ms.names)
    assert len(set(ms.names)) == len(ms.names)  # every distinct element once
    b = Arrangement.parse(ms, arrangement)
    q = np.array([0.3, -0.4, 1.0])
    assert np.abs(Chain.of(a).fk(q) - Chain.of(b).fk(q)).max() < 1e-9
    assert arrangement in r.output

    r = CliRunner().invoke(main, ["export", "hrdf", str(tmp_path / "nothing"), "--out", str(out)])
    assert r.exit_code == 2 and "result.json" in r.output


# -- refusals and HRDF value syntax -----------------------------------------------------------------------------------
def test_export_refuses_non_hebi_modules_by_name(hebi11):
    servo = Module("servo", "actuator", ("mount", "link-output"), "actuator-output", Origin((0, 0, 0.03)), 0.2,
                   joint=Joint(-2, 2, 6.0))
    ms = ModuleSet("mixed", list(hebi11.modules) + [servo])
    with pytest.raises(ValueError, match="'servo'.*not a HEBI X-series part"):
        export_hrdf(Arrangement.parse(ms, "base-up > servo > link-0.25 > X5-9 > tool"))
    odd = Module("x5-strong", "actuator", ("mount",), "actuator-output", Origin((0, 0, X5_H)), 0.36,
                 joint=Joint(-2, 2, 99.0))
    ms = ModuleSet("mixed2", list(hebi11.modules) + [odd])
    with pytest.raises(ValueError, match="'x5-strong'.*peak torque 99"):
        export_hrdf(Arrangement.parse(ms, "base-up > x5-strong > tool"))


@pytest.mark.parametrize("body, message", [
    ('<rigid-body mass="0.5"/>', "rigid-body"),
    ('<joint axis="rz"/>', "joint"),
    ('<actuator type="R8-9"/>', "R8-9.*X-series"),
    ('<actuator type="X5-7"/>', "unknown type"),
    ('<actuator type="X5-9"/><link type="X5" input="Inline" extension="0.3" twist="0"/>', "Inline"),
    ('<actuator type="X5-9"><output/></actuator>', "tree"),
    ('<actuator type="X5-9"/><actuator type="X5-9"/>', "element 2 <actuator>.*X-AO-A -> X-AH-A"),
    ('<actuator type="X5-9"/><link type="X5" extension="0.3" twist="0"/><end-effector type="X5Parallel"/>',
     "element 3 <end-effector>.*X-AH-B -> X-AO-B"),
    ('<actuator type="X5-9" mass="1" mass_offset="0.1"/>', "mass and mass_offset"),
    ('<actuator type="X5-9" colour="red"/>', "colour"),
    ('<actuator type="X5-9"/><end-effector/><link type="X5" extension="0.3" twist="0"/>', "end-effector ends"),
    ('<link type="X5" extension="2 pi" twist="0"/>', "extension"),
])
def test_import_refusals(tmp_path, body, message):
    path = write(tmp_path, robot_xml(body))
    with pytest.raises(ValueError, match=message) as e:
        import_hrdf([path], "bad")
    assert "robot.hrdf" in str(e.value)


def test_unreadable_files_are_named(tmp_path):
    latin1 = tmp_path / "latin1.hrdf"
    latin1.write_bytes(robot_xml('<actuator type="X5-9" tag="Gel\xe4nk"/>').encode("latin-1"))
    torn = write(tmp_path, robot_xml('<actuator type="X5-9"/>')[:50], "torn.hrdf")
    for path, message in ((latin1, "not UTF-8"), (torn, "not well-formed XML"),
                          (tmp_path / "missing.hrdf", "cannot read")):
        with pytest.raises(ValueError, match=message) as e:
            import_hrdf([path], "bad")
        assert str(e.value).startswith(f"{path}: ")
    # the same text in UTF-8 is read, whatever the locale's encoding
    utf8 = tmp_path / "utf8.hrdf"
    utf8.write_bytes(robot_xml('<actuator type="X5-9" tag="Gel\xe4nk"/>').encode("utf-8"))
    assert read_hrdf(utf8).elements[0].attrs["tag"] == "Gel\xe4nk"


def test_hrdf_values():
    assert parse_formula("pi / 4") == pytest.approx(math.pi / 4)
    assert parse_formula("1 + 2 / (3 - 4) * 5") == pytest.approx(-9)
    assert parse_formula("32e-2*pi") == pytest.approx(0.32 * math.pi)
    assert parse_formula("-3.24E-2") == pytest.approx(-0.0324)
    assert parse_formula(".324") == pytest.approx(0.324)
    for bad in ("2 pi", "PI", "2.4.3", "2,000", "(1 + 2", ""):
        with pytest.raises(ValueError):
            parse_formula(bad)
    R = parse_rotation("Rx(pi/2)*Rz(-pi/4)*Ry(3 * pi/4 + 0.1)")
    c, s = math.cos(3 * math.pi / 4 + 0.1), math.sin(3 * math.pi / 4 + 0.1)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert np.allclose(R, Rx(math.pi / 2)[:3, :3] @ Rz(-math.pi / 4)[:3, :3] @ Ry, atol=1e-15)
    assert np.allclose(parse_rotation("1 0 0\n0 0 -1\n0 1 0"), Rx(math.pi / 2)[:3, :3])
    with pytest.raises(ValueError, match="not a rotation"):
        parse_rotation("1 0 0 0 1 0 0 0 2")


def test_robot_base_frame_becomes_a_base_mount(tmp_path):
    path = write(tmp_path, robot_xml('  <actuator type="X5-4"/>\n  <end-effector/>',
                                     attrs=' rot="Ry(pi/2)" trans="0.1 0 0.2"'), "wall.hrdf")
    imp = import_hrdf([path], "wall")
    a = imp.arrangements[0]
    assert a.names == ("base-wall", "X5-4", "end-effector")
    assert a.module_set["end-effector"].mass == 0
    T = Chain.of(a).fk([0.0])
    assert np.allclose(T[:3, 3], (0.1 + X5_H, 0, 0.2), atol=1e-12)   # Ry(pi/2) turns the first axis to +x
    back = import_hrdf([write(tmp_path, export_hrdf(a), "again.hrdf")], "wall").arrangements[0]
    assert np.abs(Chain.of(back).fk([0.7]) - Chain.of(a).fk([0.7])).max() < 1e-12
