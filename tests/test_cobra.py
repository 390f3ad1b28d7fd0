"""CoBRA task import (`modsyn tasks from-cobra`) and export: every Timor sample task (tests/fixtures/cobra, MIT) is
imported or refused with a message naming the goal, obstacle or constraint; what is imported matches the file field by
field; import -> export -> import is the identity; an imported full-pose task at a base pose is evaluated from the
command line and its robot re-checked from its URDF with pinocchio."""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, Robot, Task
from modsyn.cli import main
from modsyn.cobra import FREE_AXIS, CobraError, cobra_task, export_cobra, import_cobra
from meshes import cube_stl

SAMPLES = Path(__file__).parent / "fixtures" / "cobra"

# what each sample must give: None (imported) or the words its refusal must hold
EXPECTED = {
    "Empty.json": ["goals", "no reach or at goal"],
    "PTP_1.json": None,
    "PTP_2.json": ["obstacles[0] (ID 1001 CNC machine Quaser MV 205)", "assets/DMU_125P_compress.stl not found"],
    "PTP_3.json": ["obstacles[0] (ID 1001", "assets/QUASER_MV205_v3_compressed.stl not found"],
    "PTP_mixed_frames.json": ["goals[0] (ID 1, reach)", "projection z (1): [-0.05, -0.01]", "projection N_z (3)"],
    "PTP_pause.json": ["goals[2] (ID 3, pause)", "'pause' is not supported", "obstacles[0] (ID 1001"],
    "traj_1.json": ["goals[0] (ID 1, follow)", "'follow' is not supported"],
}


def test_every_sample_is_imported_or_refused_by_name():
    assert sorted(p.name for p in SAMPLES.glob("*.json")) == sorted(EXPECTED)
    for name, words in EXPECTED.items():
        path = SAMPLES / name
        if words is None:
            assert isinstance(import_cobra(path).task, Task)
            continue
        with pytest.raises(CobraError) as e:
            import_cobra(path)
        message = str(e.value)
        assert message.startswith(f"{path}: ") and "\n" not in message
        for w in words:
            assert w in message, (name, w, message)


def test_ptp1_field_by_field():
    raw = json.loads((SAMPLES / "PTP_1.json").read_text())
    imp = import_cobra(SAMPLES / "PTP_1.json")
    task = imp.task
    assert task.name == raw["header"]["taskName"] == "PTP_1"
    goals = raw["goals"]
    assert len(task.targets) == len(goals) == 2
    for t, g in zip(task.targets, goals):
        T = np.array(g["goalPose"]["nominal"], dtype=float)
        assert t.full_pose and np.array_equal(t.position, T[:3, 3]) and np.array_equal(t.orientation, T[:3, :3])
        assert g["goalPose"]["toleranceProjection"] == ["r_sph", "Theta_R"]
    # r_sph [0, 0.01] and Theta_R [0, 0.1] of both goals
    assert task.eps_p == 0.01 and task.eps_r == 0.1
    base = np.array(next(c for c in raw["constraints"] if c["type"] == "basePlacement")["pose"]["nominal"], float)
    assert np.array_equal(task.base, base)
    assert task.checks == ("torque",)          # joint parts q, dq, tau
    assert task.obstacles == ()
    assert any("dq" in n for n in imp.notes)   # dq is stated, not dropped silently


def test_import_export_import_is_the_identity(tmp_path):
    raw = json.loads((SAMPLES / "PTP_1.json").read_text())
    first = cobra_task(raw).task
    again = cobra_task(json.loads(json.dumps(export_cobra(first)))).task
    assert again.to_dict() == first.to_dict()
    # and with every obstacle shape, an order constraint, a free rotation and differing tolerances
    raw2 = _rich(raw)
    first = cobra_task(raw2).task
    assert [t.full_pose for t in first.targets] == [False, True, True]
    again = cobra_task(json.loads(json.dumps(export_cobra(first)))).task
    assert again.to_dict() == first.to_dict()


def _rich(raw):
    d = copy.deepcopy(raw)
    Rx90 = [[1, 0, 0, 0.5], [0, 0, -1, -0.5], [0, 1, 0, 0.4], [0, 0, 0, 1]]
    d["obstacles"] = [
        {"ID": "w", "name": "turned wall", "collision": [{"type": "box", "parameters": {"x": 0.1, "y": 1, "z": 0.2},
                                                            "pose": Rx90}]},
        {"ID": "s", "collision": [{"type": "sphere", "parameters": {"r": 0.2},
                                   "pose": [[1, 0, 0, 1.5], [0, 1, 0, 1.5], [0, 0, 1, 3], [0, 0, 0, 1]]}]},
        {"ID": "c", "collision": [{"type": "cylinder", "parameters": {"r": 0.1, "z": 2}, "pose": Rx90}]},
    ]
    third = copy.deepcopy(d["goals"][0])
    third["ID"] = "3"
    third["goalPose"]["nominal"][0][3] = 1.2
    third["goalPose"]["toleranceProjection"] = ["x", "y", "z", "N_x", "Theta_R"]
    third["goalPose"]["tolerance"] = [[-0.004, 0.005], [-0.01, 0.01], [-0.02, 0.003], [-0.05, 0.04], [0, 0.2]]
    free = copy.deepcopy(d["goals"][1])
    free["ID"] = "free"
    free["goalPose"]["toleranceProjection"] = ["r_sph", "theta"]
    free["goalPose"]["tolerance"] = [[0, 0.02], [0, math.pi]]
    d["goals"] = [d["goals"][0], third, free]
    d["constraints"].append({"type": "allGoalsFulfilledInOrder", "order": ["free", "1"]})
    return d


def test_tolerance_and_obstacle_translations():
    imp = cobra_task(_rich(json.loads((SAMPLES / "PTP_1.json").read_text())))
    task = imp.task
    # order: "free", then "1", then the unlisted "3"
    assert [t.full_pose for t in task.targets] == [False, True, True]
    assert np.array_equal(task.targets[2].position, [1.2, 1, 3])
    # x, y, z: the largest ball inside the box is 0.003; N_x [-0.05, 0.04] bounds the angle at 0.04
    assert task.eps_p == 0.003 and task.eps_r == 0.04 and task.eps_n == FREE_AXIS
    assert any("strictest" in n for n in imp.notes) and any("order" in n for n in imp.notes)
    box, sphere, cyl = task.obstacles
    assert box.kind == "box" and np.allclose(box.rotation, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    # its y side (1 m) turned to world z, its z side (0.2 m) to world y
    assert box.contains([0.5, -0.5, 0.4 + 0.45]) and not box.contains([0.5, -0.5 + 0.45, 0.4])
    assert sphere.radius == 0.2 and np.array_equal(sphere.center, [1.5, 1.5, 3])
    assert cyl.kind == "cylinder" and np.allclose(cyl.axis, [0, -1, 0]) and cyl.length == 2


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["goals"][0]["goalPose"].update(toleranceProjection=["r_sph", "Theta_R"],
                                                tolerance=[[0.001, 0.01], [0, 0.1]]), "goals[0] (ID 1, at)"),
    (lambda d: d["goals"][0]["goalPose"].update(toleranceProjection=["Theta_R"], tolerance=[[0, 0.1]]),
     "the position is free"),
    (lambda d: d["goals"][0]["goalPose"].update(toleranceProjection=["r_sph", "phi_sph"],
                                                tolerance=[[0, 0.01], [0, 1]]), "projection phi_sph"),
    (lambda d: d["goals"][0].update(type="returnTo"), "goal type 'returnTo'"),
    (lambda d: d["constraints"][3]["pose"].update(toleranceProjection=["x"], tolerance=[[-0.1, 0.1]]),
     "constraints[3] (basePlacement): a free base placement"),
    (lambda d: d["constraints"].append({"type": "endEffector", "pose": {}}), "constraints[4] (endEffector)"),
    (lambda d: d["header"].update(gravity=[0, 0, -1.62]), "constraints[0] (joint): tau under gravity"),
    (lambda d: d["obstacles"].append({"ID": "m", "collision": [{"type": "mesh", "parameters": {"file": "no.stl"}}]}),
     "obstacles[0] (ID m) collision[0]: collision mesh no.stl not found"),
])
def test_what_cannot_be_kept_is_refused_by_name(edit, words):
    d = json.loads((SAMPLES / "PTP_1.json").read_text())
    edit(d)
    with pytest.raises(CobraError, match=None) as e:
        cobra_task(d)
    assert words in str(e.value), str(e.value)


def test_a_mesh_whose_file_exists_becomes_its_bounding_box(tmp_path):
    d = json.loads((SAMPLES / "PTP_2.json").read_text())
    (tmp_path / "assets").mkdir()
    # in millimetres, as the sample's scale 0.001 expects: 400 x 200 x 100 mm, centred at (100, 0, 50) mm
    cube_stl(tmp_path / "assets" / "DMU_125P_compress.stl", (-100, -100, 0), (300, 100, 100))
    d["goals"] = d["goals"][:1]
    path = tmp_path / "PTP_2.json"
    path.write_text(json.dumps(d))
    imp = import_cobra(path)
    (box,) = imp.task.obstacles
    assert box.size == pytest.approx([0.4, 0.2, 0.1])
    # the sample's mesh pose: translation (-1, 0.85, 2.3), no rotation
    assert box.center == pytest.approx([-1 + 0.1, 0.85, 2.3 + 0.05])
    assert any("bounding box" in n and "DMU_125P_compress.stl" in n for n in imp.notes)


def test_cli_from_cobra_all_samples(tmp_path):
    out = tmp_path / "tasks"
    r = CliRunner().invoke(main, ["tasks", "from-cobra", *sorted(map(str, SAMPLES.glob("*.json"))), "--out", str(out)])
    assert r.exit_code == 2
    assert sorted(p.name for p in out.glob("*.json")) == ["PTP_1.json"]
    err = [line for line in r.output.splitlines() if line.startswith("modsyn: error: ")]
    refused = [n for n, w in EXPECTED.items() if w is not None]
    assert len(err) == len(refused) + 1 and "6 of 7 CoBRA file(s) refused" in err[-1]
    for n in refused:
        assert any(n in line and EXPECTED[n][0] in line for line in err), n
    written = Task.load(out / "PTP_1.json")
    assert written.to_dict() == import_cobra(SAMPLES / "PTP_1.json").task.to_dict()
    back = tmp_path / "back.json"
    r = CliRunner().invoke(main, ["tasks", "to-cobra", str(out / "PTP_1.json"), "--out", str(back)])
    assert r.exit_code == 0, r.output
    assert import_cobra(back).task.to_dict() == written.to_dict()


def test_imported_full_pose_task_at_a_base_is_evaluated_and_rechecked(hebi11, tmp_path):
    """A CoBRA task made here from FK of a known arm standing at a base pose (Whitman2020 tolerances, 1 mm and
    0.5 deg): imported, evaluated by `modsyn evaluate`, and the result re-checked from its robot.urdf."""
    text = ("base-up > X5-9 > link-0.25 > X5-9 > link-0.50-twist > X5-9 > link-0.50 > X5-9 > link-0.25-twist > X5-9 "
            "> link-0.25 > X5-9 > tool")
    arrangement = Arrangement.parse(hebi11, text)
    B = np.eye(4)
    B[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    B[:3, 3] = (0.4, -0.3, 0.2)
    robot = Robot(arrangement, B)
    rng = np.random.default_rng(3)
    checker = robot.collision_checker()
    poses = []
    while len(poses) < 3:
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
        if not checker.collides(q):
            poses.append(robot.fk(q))
    d = json.loads((SAMPLES / "PTP_1.json").read_text())
    d["constraints"][3]["pose"]["nominal"] = B.tolist()
    d["goals"] = [{"ID": str(k), "type": "reach", "goalPose": {
        "nominal": T.tolist(), "toleranceProjection": ["x", "y", "z", "Theta_R"],
        "tolerance": [[-0.001, 0.001]] * 3 + [[0, math.radians(0.5)]]}} for k, T in enumerate(poses)]
    cobra = tmp_path / "made.json"
    cobra.write_text(json.dumps(d))
    r = CliRunner().invoke(main, ["tasks", "from-cobra", str(cobra), "--out", str(tmp_path / "tasks")])
    assert r.exit_code == 0, r.output
    out = tmp_path / "result"
    r = CliRunner().invoke(main, ["evaluate", str(tmp_path / "tasks" / "made.json"), "--set", "hebi-11",
                                  "--arrangement", text, "--option", "restarts=32", "--out", str(out)])
    assert r.exit_code == 0, r.output
    result = json.loads((out / "result.json").read_text())
    assert result["evaluators"] == ["casadi-ik", "torque"]     # the tau constraint switched the torque check on
    model = pin.buildModelFromUrdf(str(out / "robot.urdf"))
    data = model.createData()
    tip = model.getFrameId("tip")
    reached = 0
    for T, res in zip(poses, result["targets"]):
        pin.framesForwardKinematics(model, data, np.array(res["joint_angles"]))
        M = data.oMf[tip]
        angle = float(np.linalg.norm(pin.log3(T[:3, :3].T @ M.rotation)))
        assert res["orientation_error"] == pytest.approx(angle, abs=1e-9)
        if res["reached"]:
            reached += 1
            assert np.linalg.norm(M.translation - T[:3, 3]) <= 0.001 and angle <= math.radians(0.5)
    assert reached == len(poses)
