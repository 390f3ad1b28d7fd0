"""The `ompl-motion` evaluator (after `casadi-ik`): a collision-free joint-space path between consecutive targets.

Acceptance: a partition wall. A floor 5 cm under the base, and two boxes along the x axis (|y| <= 0.05) from below
the floor to 1.5 m up and out to 1.5 m (0.3 <= |x| <= 1.5), beyond either arm's reach (at most 1.12 m and 1.24 m by
the sum of the module offsets): the one way from the +y side of the workspace to the -y side is a slot 0.6 m wide
around the base. The two targets sit on either side of the wall, tool axis up, in the plane of the short arm.

The short arm (two vertical axes, two 0.5 m links) reaches both without collision, but to swing from one to the other
its first joint has to pass 0 (its limits [-pi, pi] close the way round the back), and there its first link, rigid
with joint 1, lies along +x out to 0.52 m, through the wall, whatever joint 2 does: no path exists. The tall arm (a
vertical axis, then three horizontal ones after a bracket) stands up in the slot, turns, and comes down again.

Every claim about a path is checked against a model loaded from the exported URDF, not the robot's own.
"""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

from modsyn import Arrangement, Box, Robot, Target, Task
from modsyn.cli import main
from modsyn.evaluation import EvaluatorStack

from conftest import LINK_D, TOOL_TIP, X5_HEIGHT, UrdfCheck, hand_length, verify
from test_picture import scene_of

SHORT = "base-up > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"
TALL = ("base-up > X5-9 > bracket-light-right > X5-9 > link-0.50 > X5-9 > link-0.25 > X5-9 > link-0.25-twist "
        "> tool")
PLANE_Z = 2 * X5_HEIGHT + 2 * (2 * LINK_D) + TOOL_TIP   # the short arm's tip height, whatever its joint angles
WALLS = tuple(Box([s * 0.9, 0.0, 0.0], [1.2, 0.1, 3.0]) for s in (1, -1))
FLOOR = Box([0.0, 0.0, -0.1], [3.0, 3.0, 0.1])
FINE = 1e-3   # rad between the independent checks along a path (the planner checks every 0.0126 rad for 4 joints)


def wall_task() -> Task:
    a, r = math.radians(70), 0.55
    return Task([Target([r * math.cos(a), s * r * math.sin(a), PLANE_Z], [0, 0, 1]) for s in (1, -1)],
                boxes=(*WALLS, FLOOR), name="partition wall")


class PathCheck(UrdfCheck):
    """UrdfCheck plus a fast yes/no query for thousands of configurations: the same URDF geometry, the same pairs
    (modules neither equal nor adjacent, and every shape against every box), in one pinocchio GeometryModel."""

    def __init__(self, urdf_path, obstacles=()):
        super().__init__(urdf_path, obstacles)
        gm = self.geom.copy()
        n = len(gm.geometryObjects)
        for k, b in enumerate(obstacles):
            gm.addGeometryObject(pin.GeometryObject(f"box{k}", 0, pin.SE3(np.eye(3), np.asarray(b.center, float)),
                                                    self.obstacles[k][0]))
        for a in range(n):
            for c in range(a + 1, n):
                if abs(self.module_of[a] - self.module_of[c]) > 1:
                    gm.addCollisionPair(pin.CollisionPair(a, c))
            for k in range(len(obstacles)):
                gm.addCollisionPair(pin.CollisionPair(a, n + k))
        self.fast_geom, self.fast_data = gm, pin.GeometryData(gm)

    def collides(self, q) -> bool:
        return bool(pin.computeCollisions(self.model, self.data, self.fast_geom, self.fast_data,
                                          np.asarray(q, dtype=float), True))

    def colliding_steps(self, Q, step=FINE) -> int:
        """Configurations in collision along the straight joint-space edges of Q, `step` rad apart or closer."""
        Q = np.asarray(Q, dtype=float)
        bad = 0
        for qa, qb in zip(Q[:-1], Q[1:]):
            k = max(1, math.ceil(np.linalg.norm(qb - qa) / step))
            bad += sum(self.collides(qa + t * (qb - qa)) for t in np.linspace(0.0, 1.0, k + 1))
        return bad


@pytest.fixture(scope="module")
def wall(reg, hebi11, tmp_path_factory):
    """Both arms on the wall task, with IK alone and with IK + motion (evaluated once: the failing plan takes its
    whole time limit)."""
    task = wall_task()
    ik = EvaluatorStack([reg.evaluator("casadi-ik")])
    both = EvaluatorStack([reg.evaluator("casadi-ik"), reg.evaluator("ompl-motion")])
    out = {"task": task}
    for key, text in (("short", SHORT), ("tall", TALL)):
        robot = Robot(Arrangement.parse(hebi11, text))
        path = tmp_path_factory.mktemp(key) / "robot.urdf"
        path.write_text(robot.urdf())
        out[key] = {"robot": robot, "check": PathCheck(path, task.obstacles),
                    "ik": ik.evaluate(robot, task), "motion": both.evaluate(robot, task)}
    return out


def test_the_short_arm_reaches_both_targets_but_has_no_way_through(wall):
    s, task = wall["short"], wall["task"]
    for arm in (s, wall["tall"]):                          # neither can go round the far ends or over the top
        assert hand_length(arm["robot"].arrangement) < 1.5
    assert verify(s["check"], task, s["ik"]) == 2          # casadi-ik alone accepts it
    q1, q2 = (np.asarray(r.joint_angles) for r in s["ik"].targets)
    assert q1[0] > 0 > q2[0]                               # joint 1 must pass 0 ...
    for elbow in np.linspace(-math.pi, math.pi, 13):       # ... where link 1 is in the wall, whatever joint 2 does
        hits = s["check"].collisions([0.0, elbow])
        assert any(a.startswith("m2_link-0.50") and b == "obstacle 0" for a, b, _ in hits), hits


def test_ompl_motion_rejects_the_short_arm(wall):
    s, task = wall["short"], wall["task"]
    ev = s["motion"]
    assert not ev.feasible and ev.evaluators == ("casadi-ik", "ompl-motion")
    first, second = ev.targets
    assert first.reached and not second.reached and second.failure == "motion"
    for r, r_ik in zip(ev.targets, s["ik"].targets):       # the IK answers are kept, only the verdict changes
        np.testing.assert_array_equal(r.joint_angles, r_ik.joint_angles)
        assert r.position_error == r_ik.position_error and r.axis_error == r_ik.axis_error
    assert verify(s["check"], task, ev, extra_failures=("motion",)) == 1
    [seg] = ev.extra["motion"]
    assert seg["from"] == 0 and seg["to"] == 1 and seg["success"] is False
    assert seg["path"] == [] and seg["waypoints"] == 0 and seg["seconds"] > 0
    assert "from target 1 to target 2" in seg["message"]
    print(f"\nshort arm: no path; planner gave up after {seg['seconds']:.3f} s")


def test_ompl_motion_passes_the_tall_arm_with_a_true_path(wall):
    t, task = wall["tall"], wall["task"]
    check = t["check"]
    assert verify(check, task, t["ik"]) == 2
    ev = t["motion"]
    assert ev.feasible and verify(check, task, ev) == 2
    [seg] = ev.extra["motion"]
    assert seg["from"] == 0 and seg["to"] == 1 and seg["success"] is True
    Q = np.array(seg["path"])
    assert Q.shape == (seg["waypoints"], 4) and seg["waypoints"] >= 2
    np.testing.assert_array_equal(Q[0], ev.targets[0].joint_angles)
    np.testing.assert_array_equal(Q[-1], ev.targets[1].joint_angles)
    assert all(check.within_limits(q) for q in Q)
    assert all(check.collisions(q) == [] for q in Q)      # the pure-coal check of conftest at every waypoint
    assert check.colliding_steps(Q) == 0                   # and the fast one, every milliradian between them
    assert seg["length"] == pytest.approx(np.linalg.norm(np.diff(Q, axis=0), axis=1).sum(), rel=1e-12)
    # the straight line between the two IK solutions goes through the wall: the planner had work to do
    assert check.colliding_steps([Q[0], Q[-1]]) > 0
    line = np.linspace(Q[0], Q[-1], 40)                    # where the fast check agrees with conftest's
    verdicts = [check.collides(q) for q in line]
    assert verdicts == [bool(check.collisions(q)) for q in line] and True in verdicts and False in verdicts
    json.dumps(ev.to_dict(), allow_nan=False)              # result.json takes it as it is
    print(f"\ntall arm: {seg['waypoints']} waypoints, {seg['length']:.3f} rad (straight line "
          f"{np.linalg.norm(Q[-1] - Q[0]):.3f}), planned in {seg['seconds']:.3f} s, simplified in "
          f"{seg['simplify_seconds']:.3f} s")


def test_paths_repeat_with_the_seed(wall, reg):
    t, task = wall["tall"], wall["task"]
    again = reg.evaluator("ompl-motion").evaluate(t["robot"], task, t["ik"])
    assert again.extra["motion"][0]["path"] == t["motion"].extra["motion"][0]["path"]


def test_another_planner_and_resolution(wall, reg):
    t, task = wall["tall"], wall["task"]
    # slower than RRTConnect here (about 0.2 s against 0.05 s): a generous limit, nothing here is about speed
    ev = reg.evaluator("ompl-motion", planner="BKPIECE1", resolution=0.0005, time_limit=5.0, seed=7).evaluate(
        t["robot"], task, t["ik"])
    [seg] = ev.extra["motion"]
    assert ev.feasible and seg["success"]
    Q = np.array(seg["path"])
    np.testing.assert_array_equal(Q[0], t["ik"].targets[0].joint_angles)
    np.testing.assert_array_equal(Q[-1], t["ik"].targets[1].joint_angles)
    assert t["check"].colliding_steps(Q) == 0


def test_a_failed_segment_fails_the_target_at_its_end(wall, reg):
    """Three targets, the first two on the same side of the wall: 1 -> 2 is planned, 2 -> 3 cannot be."""
    s = wall["short"]
    a, b = wall["task"].targets
    task = wall["task"].with_targets([a, Target([0.8 * math.cos(math.pi / 4), 0.8 * math.sin(math.pi / 4), PLANE_Z],
                                                [0, 0, 1]), b])
    ev = EvaluatorStack([reg.evaluator("casadi-ik"), reg.evaluator("ompl-motion")]).evaluate(s["robot"], task)
    assert [r.reached for r in ev.targets] == [True, True, False] and ev.targets[2].failure == "motion"
    assert verify(s["check"], task, ev, extra_failures=("motion",)) == 2
    first, second = ev.extra["motion"]
    assert (first["from"], first["to"], first["success"]) == (0, 1, True)
    assert (second["from"], second["to"], second["success"]) == (1, 2, False)
    assert "from target 2 to target 3" in second["message"]
    Q = np.array(first["path"])
    np.testing.assert_array_equal(Q[0], ev.targets[0].joint_angles)
    np.testing.assert_array_equal(Q[-1], ev.targets[1].joint_angles)
    assert all(s["check"].within_limits(q) for q in Q) and s["check"].colliding_steps(Q) == 0


def test_refusals(reg, hebi11):
    robot = Robot(Arrangement.parse(hebi11, SHORT))
    with pytest.raises(ValueError, match="casadi-ik"):
        reg.evaluator("ompl-motion").evaluate(robot, wall_task(), None)
    with pytest.raises(ValueError, match="casadi-ik"):
        EvaluatorStack([reg.evaluator("ompl-motion")]).evaluate(robot, wall_task())
    with pytest.raises(ValueError, match="unknown planner 'RRTWhatever'.*RRTConnect"):
        reg.evaluator("ompl-motion", planner="RRTWhatever")
    for bad in (0, -0.1, 1.5):
        with pytest.raises(ValueError, match="resolution"):
            reg.evaluator("ompl-motion", resolution=bad)
    with pytest.raises(ValueError, match="time_limit"):
        reg.evaluator("ompl-motion", time_limit=0)


def test_nothing_is_planned_when_ik_misses_a_target(reg, hebi11):
    robot = Robot(Arrangement.parse(hebi11, SHORT))
    task = wall_task()
    task = task.with_targets([*task.targets, Target([0.0, 0.0, 3.0], [0, 0, 1])])   # 3 m up: out of reach
    ik = reg.evaluator("casadi-ik").evaluate(robot, task)
    ev = reg.evaluator("ompl-motion").evaluate(robot, task, ik)
    assert ev.extra["motion"] == [] and "2 of 3 targets" in ev.extra["motion_note"]
    assert [r.reached for r in ev.targets] == [r.reached for r in ik.targets] == [True, True, False]


def test_search_animates_the_planned_paths(tmp_path, hebi11):
    """`modsyn search` with the motion evaluator: result.json carries the segments, robot.html animates them."""
    res = CliRunner().invoke(main, ["plugins"])
    assert re.search(r"^evaluator\s+ompl-motion\s", res.stdout, re.M), res.stdout
    swing = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > tool"))
    targets = [swing.fk([q]) for q in (1.2, -1.2)]
    task_file = tmp_path / "swing.json"
    task_file.write_text(json.dumps({
        "name": "swing", "targets": [{"position": T[:3, 3].tolist(), "axis": T[:3, 2].tolist()} for T in targets],
        "obstacles": {"boxes": [{"center": [-0.45, 0.0, 0.12], "size": [0.1, 0.1, 0.3]}]}}))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["search", str(task_file), "--set", "hebi-11", "--searcher", "best-first",
                                    "--heuristic", "none", "--max-evaluations", "50", "--evaluator", "casadi-ik",
                                    "--evaluator", "ompl-motion", "--out", str(out)])
    assert res.exit_code == 0, res.output
    result = json.loads((out / "result.json").read_text())
    assert result["feasible"] and [p["name"] for p in result["plugins"]["evaluators"]] == ["casadi-ik", "ompl-motion"]
    [seg] = result["motion"]
    assert seg["success"] and seg["path"][0] == result["targets"][0]["joint_angles"]
    assert seg["path"][-1] == result["targets"][1]["joint_angles"]
    [anim] = scene_of(out / "robot.html")["paths"]
    assert anim["label"] == "T1 \u2192 T2"
    np.testing.assert_allclose(anim["frames"][0]["q"], seg["path"][0], atol=1e-9)
    np.testing.assert_allclose(anim["frames"][-1]["q"], seg["path"][-1], atol=1e-9)
