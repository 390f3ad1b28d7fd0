"""Timor / CoBRA module database import: the fixture (Timor's published modules.json format: a base, two revolute
joint modules, two links, an end-effector) becomes a catalogue whose arm has the forward kinematics worked out by hand
from the file's poses, whose connection rule is Timor's connector compatibility, and unsupported parts are refused by
name."""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, ModuleSet, Robot
from modsyn.chain import Chain
from modsyn.cli import main
from modsyn.timor import TimorImportError, import_timor, load_timor_modules

FIXTURE = Path(__file__).parent / "fixtures" / "timor_modules.json"
ARM = "base > J_roll > J_roll-distal > tube_300 > J_pitch > J_pitch-distal > elbow > gripper"


def Tz(z):
    T = np.eye(4)
    T[2, 3] = z
    return T


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def hand_fk(q1, q2):
    """The fixture's chain, from its numbers: each module is (input connector pose x Rx(pi))^-1 ... output pose.
    base: world = base body, output at z 0.1. J_roll: input 0.05 below the body origin, joint at the body origin
    about z, child body 0.05 up the joint, output 0.05 up the child. tube_300: 0.15 + 0.15. J_pitch: input 0.04
    below, joint frame Tz(0.05) Ry(pi/2) (axis along the body's x), child Ry(-pi/2), output 0.06 up the child.
    elbow: input 0.1 below, output at (0.1, 0, 0.1) turned Ry(pi/2). gripper: input 0.02 below, tcp 0.08 up."""
    base = Tz(0.1)
    roll = Tz(0.05) @ Rz(q1) @ Tz(0.05) @ Tz(0.05)
    tube = Tz(0.15) @ Tz(0.15)
    pitch = Tz(0.04) @ Tz(0.05) @ Ry(math.pi / 2) @ Rz(q2) @ Ry(-math.pi / 2) @ Tz(0.06)
    elbow = Tz(0.1) @ np.block([[Ry(math.pi / 2)[:3, :3], np.array([[0.1], [0], [0.1]])], [np.zeros((1, 3)), 1]])
    gripper = Tz(0.02) @ Tz(0.08)
    return base @ roll @ tube @ pitch @ elbow @ gripper


@pytest.fixture(scope="module")
def timor_set():
    return import_timor(FIXTURE, "timor-kit").module_set


def test_modules_kinds_and_connection_rule(timor_set):
    ms = timor_set
    assert ms.names == ("base", "J_roll", "J_roll-distal", "tube_300", "J_pitch", "J_pitch-distal", "elbow",
                        "gripper")
    kinds = {m.name: m.kind for m in ms.modules}
    assert kinds == {"base": "base", "J_roll": "actuator", "J_roll-distal": "link", "tube_300": "link",
                     "J_pitch": "actuator", "J_pitch-distal": "link", "elbow": "link", "gripper": "end_effector"}
    # every male flange (0.08) output takes every female flange (0.08) input; a joint's distal body only follows it
    anything = ("J_roll", "tube_300", "J_pitch", "elbow", "gripper")
    for name in ("base", "J_roll-distal", "tube_300", "J_pitch-distal", "elbow"):
        assert ms.successors(name) == anything
    assert ms.successors("J_roll") == ("J_roll-distal",)
    assert ms.successors("J_pitch") == ("J_pitch-distal",)
    assert ms.successors("gripper") == ()
    roll, pitch = ms["J_roll"].joint, ms["J_pitch"].joint
    assert (roll.lower, roll.upper, roll.peak_torque, roll.max_velocity) == (-2.5, 2.5, 20.0, 3.0)
    # infinite Timor limits: a revolute joint's full turn
    assert (pitch.lower, pitch.upper, pitch.peak_torque) == (-math.pi, math.pi, 30.0)


def test_forward_kinematics_by_hand(timor_set):
    a = Arrangement.parse(timor_set, ARM)
    chain, robot = Chain.of(a), Robot(a)
    # at zero: z 0.1 + 0.15 + 0.3 + 0.15 = 0.7 up to the elbow, which adds (0.1, 0, 0.1) and points the tool along +x;
    # the gripper then adds 0.02 + 0.08 along x
    T = chain.fk([0, 0])
    assert np.abs(T[:3, 3] - (0.2, 0, 0.9)).max() < 1e-12
    assert np.abs(T[:3, 2] - (1, 0, 0)).max() < 1e-12
    # pitch (axis +x through z 0.64) a quarter turn takes the tip from (0.2, 0, 0.26) above it to (0.2, -0.26, 0);
    # roll a quarter turn then maps (x, y) -> (-y, x); the tool axis goes +x -> +x -> +y
    T = chain.fk([math.pi / 2, math.pi / 2])
    assert np.abs(T[:3, 3] - (0.26, 0.2, 0.64)).max() < 1e-12
    assert np.abs(T[:3, 2] - (0, 1, 0)).max() < 1e-12
    for q in np.random.default_rng(3).uniform(-2.5, 2.5, (10, 2)):
        assert np.abs(chain.fk(q) - hand_fk(*q)).max() < 1e-12
        assert np.abs(robot.fk(q) - hand_fk(*q)).max() < 1e-12


def test_masses_inertias_and_shapes_are_placed(timor_set):
    ms = timor_set
    a = Arrangement.parse(ms, ARM)
    assert a.mass == pytest.approx(0.8 + 0.5 + 0.2 + 0.4 + 0.6 + 0.3 + 0.25 + 0.15, abs=1e-12)
    # the proximal body's r_com (0, 0, -0.02) in the input frame 0.05 below the body origin
    assert ms["J_roll"].com == pytest.approx((0, 0, 0.03))
    # the distal body is placed in the joint frame: Ry(-pi/2) (0, 0, 0.03) = (-0.03, 0, 0), inertia axes turned alike
    assert ms["J_pitch-distal"].com == pytest.approx((-0.03, 0, 0), abs=1e-12)
    assert ms["J_pitch-distal"].inertia[:3] == pytest.approx((1e-4, 2e-4, 2e-4))
    assert ms["J_pitch-distal"].mass == 0.3 and ms["J_pitch"].mass == 0.6
    tube = ms["tube_300"].shapes
    assert [(s.type, s.dims) for s in tube] == [("cylinder", (0.03, 0.3))]
    assert tube[0].origin.xyz == pytest.approx((0, 0, 0.15))
    assert [s.type for s in ms["J_pitch-distal"].shapes] == ["sphere"]
    assert [s.type for s in ms["elbow"].shapes] == ["box", "box"]
    assert ms["elbow"].shapes[1].origin.xyz == pytest.approx((0.05, 0, 0.2))
    # the joint carries the distal body: the pitch joint's gravity torque with the arm turned horizontal. At zero the
    # distal centres of mass sit above the pitch axis (z 0.64) by: J_pitch-distal 0.03 (0.03 up its child frame);
    # elbow 0.19 (its body 0.06 + 0.1 up, com 0.03 higher); gripper 0.26 (its body 0.02 along the tool from the
    # elbow output at z 0.9, com 0.02 further along x, so at the output's height). A quarter turn makes those
    # heights horizontal levers; the proximal bodies (J_pitch's own 0.6 kg included) add nothing.
    tau = Robot(a).gravity_torques([0.0, math.pi / 2])
    assert abs(tau[1]) == pytest.approx(9.81 * (0.3 * 0.03 + 0.25 * 0.19 + 0.15 * 0.26), rel=1e-9)


def test_connector_compatibility_needs_type_size_and_gender():
    data = load_timor_modules(FIXTURE)
    changed = copy.deepcopy(data)
    by_id = {m["header"]["ID"]: m for m in changed}
    by_id["tube_300"]["bodies"][0]["connectors"][0]["size"] = [0.06]        # other size
    by_id["elbow"]["bodies"][0]["connectors"][0]["type"] = "bayonet"         # other type
    ms = import_timor(changed, "changed").module_set
    assert ms.successors("base") == ("J_roll", "J_pitch", "gripper")
    # a hermaphroditic pair mates with itself, not with a male
    for c in by_id["tube_300"]["bodies"][0]["connectors"]:
        c["gender"], c["size"] = "h", [0.08]
    with pytest.raises(TimorImportError, match="module tube_300.*which one faces the base"):
        import_timor(changed, "changed")


def _refused(data, module_id, edit):
    bad = copy.deepcopy(data)
    edit(next(m for m in bad if m["header"]["ID"] == module_id))
    return bad


@pytest.mark.parametrize("module_id, edit, message", [
    ("elbow", lambda m: m["bodies"][0]["collision"].append(
        {"type": "mesh", "parameters": {"file": "elbow.stl"}, "pose": np.eye(4).tolist()}),
     "module elbow: body elbow_body: collision 2 \\(mesh\\): collision meshes are not supported"),
    ("tube_300", lambda m: m["bodies"][0]["connectors"].append(
        {"ID": "tube_side", "pose": np.eye(4).tolist(), "gender": "m", "type": "flange", "size": [0.08]}),
     "module tube_300: has 3 connector\\(s\\) \\(tube_in, tube_out, tube_side\\)"),
    ("J_roll", lambda m: m["joints"][0].update(type="prismatic"),
     "module J_roll: joint roll is prismatic: only revolute"),
    ("J_pitch", lambda m: m["joints"][0].update(passive=True), "module J_pitch: joint pitch is passive"),
    ("J_roll", lambda m: m["joints"][0].update(parent="roll_dist", child="roll_prox"),
     "module J_roll: joint roll: the input connector roll_in must be on the joint's parent"),
    ("tube_300", lambda m: m["bodies"][0]["collision"][0].update(type="capsule"), "geometry type 'capsule'"),
    ("elbow", lambda m: m["bodies"][0]["connectors"][0].update(pose=[[1, 0, 0], [0, 1, 0]]),
     "module elbow: body elbow_body: connector elbow_in: a pose is a 4x4"),
])
def test_unsupported_parts_are_refused_by_name(module_id, edit, message):
    bad = _refused(load_timor_modules(FIXTURE), module_id, edit)
    with pytest.raises(TimorImportError, match=message):
        import_timor(bad, "bad")
    # or left out, with the reason, where the user asks for the rest
    imp = import_timor(bad, "rest", skip_unsupported=True)
    assert module_id not in imp.module_set.names and len(imp.skipped) == 1 and module_id in imp.skipped[0]


def test_cli_from_timor(tmp_path):
    out = tmp_path / "timor-kit.json"
    r = CliRunner().invoke(main, ["sets", "from-timor", str(FIXTURE), "--name", "timor-kit", "--out", str(out)])
    assert r.exit_code == 0, r.output
    ms = ModuleSet.load(out)
    assert ms.name == "timor-kit" and len(ms) == 8
    assert np.abs(Chain.of(Arrangement.parse(ms, ARM)).fk([0.4, -0.9]) - hand_fk(0.4, -0.9)).max() < 1e-12
    bad = tmp_path / "modules.json"
    data = json.loads(FIXTURE.read_text())
    data["modules"][1]["joints"][0]["type"] = "prismatic"
    bad.write_text(json.dumps(data))
    r = CliRunner().invoke(main, ["sets", "from-timor", str(bad), "--name", "x", "--out", str(tmp_path / "x.json")])
    assert r.exit_code == 2 and "J_roll" in r.output and "prismatic" in r.output
