"""The HRDF files modsyn writes, read back by HEBI's own library (libhebi, shipped in the `hebi-py` wheel).

An independent check of modsyn's HRDF export and import: HEBI's robot model of the same file must have modsyn's tip
pose at any joint angles and modsyn's total mass. Skipped where hebi-py is not installed.

What libhebi 2.27 (hebi-py 2.16.1) does, measured, which sets the tolerances below:
- it evaluates the formula constant `pi` in single precision (twist="pi/2" gives cos = -4.37e-8, i.e.
  cos(float32(pi/2))), so the tip of a file whose twists are written "pi/2" / "pi" is off by up to ~1.5e-7 m / rad
  at random angles, as it is for HEBI's own published files, which write twists the same way;
- its bracket offsets and masses and the X5Parallel gripper's tip and mass are single-precision constants
  (0.043 -> 0.04300000146, 0.1 kg -> 0.10000000149 kg, 0.2464 kg -> 0.24639999866 kg): a few 1e-9 each;
- numbers written out in full (actuator heights, link lengths, masses, Custom end-effector frames) it keeps in
  double precision, to 1e-15.
So the same file with each `pi` formula written as the double it stands for must agree to 1e-8; as written, to 1e-6.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

hebi = pytest.importorskip("hebi")
from hebi import robot_model  # noqa: E402

from modsyn import Robot  # noqa: E402
from modsyn.arrangement import random_arrangement  # noqa: E402
from modsyn.chain import Chain  # noqa: E402
from modsyn.hrdf import export_hrdf, import_hrdf  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures"

AS_WRITTEN = 1e-6     # libhebi's single-precision `pi`, over a chain of up to 7 twists and ~3.5 m of reach
FULL_DOUBLES = 1e-8   # libhebi's single-precision bracket and gripper constants only
MASS_TOL = 5e-8       # single-precision bracket and gripper masses (<= 3.6e-9 each, at most 8 of them)
LIBHEBI_A2085_06 = 3.724   # reference/hebi-x-series.md: the arm with its X5Parallel gripper, by libhebi


def pi_as_double(text: str) -> str:
    """The HRDF text with every attribute value that is a formula in `pi` replaced by the double it stands for."""
    def value(m):
        v = eval(m.group(1), {"__builtins__": {}}, {"pi": math.pi})   # formulas of numbers, pi, + - * / only
        return f'="{float(v)!r}"'
    return re.sub(r'="([-+*/ .\d]*pi[-+*/ .\dpi]*)"', value, text)


def load(path: Path):
    warned = []
    model = robot_model.import_from_hrdf(str(path), warning_callback=warned.append)
    assert not warned, f"libhebi warned on {path.name}: {warned}"
    return model


def test_pi_as_double():
    text = '<link type="X5" extension="0.25" twist="pi/2"/><link extension="0.5" twist="-3*pi/2"/><x a="0"/>'
    assert pi_as_double(text) == ('<link type="X5" extension="0.25" twist="1.5707963267948966"/>'
                                  '<link extension="0.5" twist="-4.71238898038469"/><x a="0"/>')


def test_libhebi_reads_modsyn_exports_as_modsyn_does(hebi16, tmp_path):
    rng = np.random.default_rng(2024)
    worst_written = worst_doubles = worst_mass = 0.0
    bases = set()
    for k in range(20):
        a = random_arrangement(hebi16, rng)
        bases.add(a.names[0])
        text = export_hrdf(a)
        written = tmp_path / f"arm{k}.hrdf"
        written.write_text(text)
        doubles = tmp_path / f"arm{k}-doubles.hrdf"
        doubles.write_text(pi_as_double(text))
        hw, hd = load(written), load(doubles)
        assert hw.dof_count == hd.dof_count == a.n_joints

        robot, chain = Robot(a), Chain.of(a)
        for q in rng.uniform(-math.pi, math.pi, (5, a.n_joints)):
            T = chain.fk(q)
            assert np.abs(robot.fk(q) - T).max() < 1e-12
            ew = np.abs(hw.get_end_effector(q) - T).max()
            ed = np.abs(hd.get_end_effector(q) - T).max()
            assert ew < AS_WRITTEN, (str(a), q, ew)
            assert ed < FULL_DOUBLES, (str(a), q, ed)
            worst_written, worst_doubles = max(worst_written, ew), max(worst_doubles, ed)

        em = abs(float(np.sum(hw.masses)) - a.mass)
        assert em < MASS_TOL, (str(a), float(np.sum(hw.masses)), a.mass)
        assert abs(float(np.sum(hd.masses)) - a.mass) < MASS_TOL
        assert chain.total_mass == pytest.approx(a.mass, abs=1e-12)
        worst_mass = max(worst_mass, em)
    # the draw covers the three base mounts, so libhebi's base frame (the robot element's rot) is checked too
    assert bases == {"base-up", "base-side", "base-down"}
    print(f"\nlibhebi vs modsyn over 20 arms x 5 angles: tip {worst_written:.3g} as written, {worst_doubles:.3g} "
          f"with pi as doubles; mass {worst_mass:.3g} kg")


def test_libhebi_reads_a2085_06_as_modsyn_does(tmp_path):
    """HEBI's A-2085-06 arm: modsyn's importer against libhebi, on the fixture files."""
    arm, gripped = import_hrdf([FIXTURES / "A-2085-06.hrdf", FIXTURES / "A-2085-06G.hrdf"], "a2085").arrangements
    assert arm is not None and gripped is not None

    # libhebi 2.27 refuses <include> ("Child element include not supported for robot element"), so its copy of
    # A-2085-06G is the arm's file with the gripper written in place of the include
    h_arm = load(FIXTURES / "A-2085-06.hrdf")
    text = (FIXTURES / "A-2085-06.hrdf").read_text()
    assert text.count("</robot>") == 1
    inline = tmp_path / "A-2085-06G-inline.hrdf"
    inline.write_text(text.replace("</robot>", '  <end-effector type="X5Parallel"/>\n</robot>'))
    h_gripped = load(inline)
    doubles = tmp_path / "A-2085-06G-doubles.hrdf"
    doubles.write_text(pi_as_double(inline.read_text()))
    h_doubles = load(doubles)
    assert h_arm.dof_count == h_gripped.dof_count == arm.n_joints == 6

    # masses: the arm alone 3.478 kg, with the gripper libhebi's 3.724 kg
    assert float(np.sum(h_arm.masses)) == pytest.approx(arm.mass, abs=MASS_TOL)
    assert float(np.sum(h_gripped.masses)) == pytest.approx(gripped.mass, abs=MASS_TOL)
    assert float(np.sum(h_gripped.masses)) == pytest.approx(LIBHEBI_A2085_06, abs=5e-4)
    assert arm.mass == pytest.approx(3.478, abs=1e-9) and gripped.mass == pytest.approx(3.7244, abs=1e-9)

    # tip pose: libhebi has no end-effector frame for a chain without an <end-effector> element (modsyn adds an
    # implicit massless one at the last output), so the arm's tip is libhebi's last output frame
    with pytest.raises(Exception, match="[Ee]nd effector"):
        h_arm.get_end_effector(np.zeros(6))
    ca, cg = Chain.of(arm), Chain.of(gripped)
    for q in np.random.default_rng(5).uniform(-math.pi, math.pi, (20, 6)):
        assert np.abs(h_arm.get_forward_kinematics("output", q)[-1] - ca.fk(q)).max() < AS_WRITTEN
        assert np.abs(h_gripped.get_end_effector(q) - cg.fk(q)).max() < AS_WRITTEN
        assert np.abs(h_doubles.get_end_effector(q) - cg.fk(q)).max() < FULL_DOUBLES
