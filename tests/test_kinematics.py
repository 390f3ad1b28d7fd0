"""Forward kinematics, inertia and collision geometry: hand-derived transforms, and pinocchio / CasADi / the plain
chain product / a pinocchio model parsed from the exported URDF all agreeing."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from modsyn import Arrangement, Robot
from modsyn import casadi_chain as cc
from modsyn.arrangement import random_arrangement

from conftest import MASS, hand_length

A = 0.03105  # X5 output height


def _case_straight(q1, q2):
    """base-up > X5-9 > link-0.50 > X5-9 > tool.

    T = Tz(a) Rz(q1) Trans(0.5, 0, 0.04) Tz(a) Rz(q2) Tz(0.05): every axis vertical, so the tip is at
    (0.5 cos q1, 0.5 sin q1, a + 0.04 + a + 0.05) with rotation Rz(q1 + q2)."""
    c, s = math.cos(q1 + q2), math.sin(q1 + q2)
    return np.array([[c, -s, 0, 0.5 * math.cos(q1)],
                     [s, c, 0, 0.5 * math.sin(q1)],
                     [0, 0, 1, 2 * A + 0.04 + 0.05],
                     [0, 0, 0, 1]])


def _case_twist(q1, q2):
    """base-up > X5-9 > link-0.50-twist > X5-9 > tool.

    T = Tz(a) Rz(q1) Trans(0.5, -0.02, 0.02) Rx(pi/2) Tz(a) Rz(q2) Tz(0.05).
    Rx(pi/2) Rz(q2) = [[c2, -s2, 0], [0, 0, -1], [s2, c2, 0]]; it sends the remaining (0, 0, a + 0.05) to
    (0, -(a + 0.05), 0), so in the frame after Rz(q1) the tip is at (0.5, -0.02 - a - 0.05, 0.02)."""
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    b = 0.02 + A + 0.05
    return np.array([[c1 * c2, -c1 * s2, s1, 0.5 * c1 + b * s1],
                     [s1 * c2, -s1 * s2, -c1, 0.5 * s1 - b * c1],
                     [s2, c2, 0, A + 0.02],
                     [0, 0, 0, 1]])


def _case_bracket(q1, q2):
    """base-side > X5-9 > bracket-light-right > X5-9 > tool.

    T = Ry(pi/2) Tz(a) Rz(q1) Trans(0, -0.043, 0.040) Rx(pi/2) Tz(a) Rz(q2) Tz(0.05).
    After Rz(q1): tip at (0, -0.043 - a - 0.05, 0.040), i.e. (b s1, -b c1, 0.04 + a) after the joint with
    b = 0.043 + a + 0.05; Ry(pi/2) maps (x, y, z) to (z, y, -x)."""
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    b = 0.043 + A + 0.05
    return np.array([[s2, c2, 0, 0.040 + A],
                     [s1 * c2, -s1 * s2, -c1, -b * c1],
                     [-c1 * c2, c1 * s2, -s1, -b * s1],
                     [0, 0, 0, 1]])


CASES = {
    "base-up > X5-9 > link-0.50 > X5-9 > tool": _case_straight,
    "base-up > X5-9 > link-0.50-twist > X5-9 > tool": _case_twist,
    "base-side > X5-9 > bracket-light-right > X5-9 > tool": _case_bracket,
}

J_MAX = 7


@pytest.fixture(scope="module")
def casadi_fk():
    return cc.fk_function(J_MAX)


def casadi_pose(f, robot, q):
    qp = np.zeros(J_MAX)
    qp[:len(q)] = q
    t, n, R = f(qp, cc.pack_fixed(robot.chain.fixed, J_MAX))
    T = np.eye(4)
    T[:3, :3] = np.array(R)
    T[:3, 3] = np.array(t).ravel()
    return T, np.array(n).ravel()


def test_hand_derived_spot_values(hebi11):
    """A few poses written out as plain numbers (no trigonometry in the expected values)."""
    r = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > tool"))
    np.testing.assert_allclose(r.fk([0, 0])[:3, 3], [0.5, 0, 0.1521], atol=1e-12)
    np.testing.assert_allclose(r.fk([math.pi / 2, 0])[:3, 3], [0, 0.5, 0.1521], atol=1e-12)
    r = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50-twist > X5-9 > tool"))
    T = r.fk([0, 0])
    np.testing.assert_allclose(T[:3, 3], [0.5, -0.10105, 0.05105], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0, -1, 0], atol=1e-12)  # tool axis turned by the twist
    r = Robot(Arrangement.parse(hebi11, "base-down > X5-9 > link-0.25 > tool"))
    # base-down is Rx(pi): z up becomes z down; y flips
    T = r.fk([math.pi / 2])
    np.testing.assert_allclose(T[:3, 3], [0, -0.25, -(A + 0.04 + 0.05)], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("text", list(CASES))
def test_two_joint_fk_equals_hand_derivation(text, hebi11, rng, casadi_fk, urdf_check):
    robot = Robot(Arrangement.parse(hebi11, text))
    check = urdf_check(robot)
    assert robot.n_joints == 2 and check.model.nq == 2
    qs = [np.zeros(2), np.array([math.pi / 2, -math.pi / 2]), np.array([math.pi, 0.3])]
    qs += [rng.uniform(-math.pi, math.pi, 2) for _ in range(20)]
    for q in qs:
        expected = CASES[text](*q)
        np.testing.assert_allclose(robot.fk(q), expected, atol=1e-12)
        np.testing.assert_allclose(robot.chain.fk(q), expected, atol=1e-12)
        T, n = casadi_pose(casadi_fk, robot, q)
        np.testing.assert_allclose(T, expected, atol=1e-12)
        np.testing.assert_allclose(n, expected[:3, 2], atol=1e-12)
        np.testing.assert_allclose(check.tip_pose(q), expected, atol=1e-12)


@pytest.mark.parametrize("set_name", ["hebi-11", "hebi-16-torque"])
def test_models_agree_on_random_arrangements(set_name, reg, rng, casadi_fk, urdf_check):
    ms = reg.module_set(set_name)
    peak = {"X5-9": 13.0, "X8-16": 38.0}
    joint_counts = set()
    for _ in range(100):
        a = random_arrangement(ms, rng)
        robot = Robot(a)
        check = urdf_check(robot)
        um, rm = check.model, robot.model
        n = a.n_joints
        joint_counts.add(n)
        assert um.nq == rm.nq == n

        # joint limits and effort: the URDF's, pinocchio's, and the reference's
        actuators = [x for x in a.names if x in peak]
        np.testing.assert_allclose(um.lowerPositionLimit, rm.lowerPositionLimit, atol=1e-12)
        np.testing.assert_allclose(um.upperPositionLimit, rm.upperPositionLimit, atol=1e-12)
        np.testing.assert_allclose(um.lowerPositionLimit, -math.pi, atol=1e-12)
        np.testing.assert_allclose(um.upperPositionLimit, math.pi, atol=1e-12)
        np.testing.assert_allclose(um.effortLimit, rm.effortLimit, atol=1e-12)
        np.testing.assert_allclose(um.effortLimit, [peak[x] for x in actuators], atol=1e-12)
        np.testing.assert_allclose(um.velocityLimit, rm.velocityLimit, atol=1e-12)

        # mass: the URDF's, pinocchio's, the catalogue's, the reference's
        expected_mass = sum(MASS[x] for x in a.names)
        assert sum(i.mass for i in um.inertias) == pytest.approx(expected_mass, abs=1e-9)
        assert sum(i.mass for i in rm.inertias) == pytest.approx(expected_mass, abs=1e-9)
        assert a.mass == pytest.approx(expected_mass, abs=1e-12)

        # collision geometry: same objects, same shapes, same placements
        gm = robot.geometry_model
        assert len(check.geom.geometryObjects) == len(gm.geometryObjects)
        rd, rgd = rm.createData(), pin.GeometryData(gm)

        for _ in range(3):
            q = rng.uniform(-math.pi, math.pi, n)
            T_pin = robot.fk(q)
            T_chain = robot.chain.fk(q)
            T_cas, n_cas = casadi_pose(casadi_fk, robot, q)
            T_urdf = check.tip_pose(q)
            np.testing.assert_allclose(T_pin, T_urdf, atol=1e-9, err_msg=str(a))
            np.testing.assert_allclose(T_chain, T_urdf, atol=1e-9, err_msg=str(a))
            np.testing.assert_allclose(T_cas, T_urdf, atol=1e-9, err_msg=str(a))
            np.testing.assert_allclose(n_cas, T_urdf[:3, 2], atol=1e-9, err_msg=str(a))
            assert np.linalg.norm(T_urdf[:3, 3]) <= hand_length(a) + 1e-9

            np.testing.assert_allclose(check.gravity(q), robot.gravity_torques(q), atol=1e-9, err_msg=str(a))

            pin.forwardKinematics(rm, rd, q)
            pin.updateGeometryPlacements(rm, rd, gm, rgd)
            check._placements(q)
            for k, (mine, theirs) in enumerate(zip(rgd.oMg, check.geom_data.oMg)):
                np.testing.assert_allclose(mine.homogeneous, theirs.homogeneous, atol=1e-9,
                                           err_msg=f"{a}: shape {k}")
        for mine, theirs in zip(gm.geometryObjects, check.geom.geometryObjects):
            assert type(mine.geometry) is type(theirs.geometry)
    assert len(joint_counts) >= 4  # the sample covers short and long chains


def test_gravity_points_down(hebi11, urdf_check):
    """A one-joint arm with a horizontal axis: the static torque is m g times the horizontal lever, by hand."""
    # base-side: joint axis +x. At q = pi/2 the link points along +y (actuator frame x = -z world, y = +y world).
    robot = Robot(Arrangement.parse(hebi11, "base-side > X5-9 > link-0.50 > tool"))
    check = urdf_check(robot)
    T = robot.fk([math.pi / 2])
    np.testing.assert_allclose(T[:3, 3], [A + 0.04 + 0.05, 0.5, 0], atol=1e-12)
    lever_mass = 0.399 * 0.25 + 0.1 * 0.5   # link COM at e/2, tool COM over the link output
    for tau in (robot.gravity_torques([math.pi / 2]), check.gravity([math.pi / 2])):
        assert abs(tau[0]) == pytest.approx(9.81 * lever_mass, rel=1e-9)
    # hanging straight down (q = 0: link along -z) needs no torque
    np.testing.assert_allclose(robot.gravity_torques([0.0]), 0, atol=1e-12)


# -- base pose -------------------------------------------------------------------------------------------------------
def _pose(R=np.eye(3), p=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_base_pose_moves_fk_urdf_and_gravity(hebi11, urdf_check, rng, casadi_fk):
    """A base pose B puts the hand-derived arm at B T(q) in every model: numpy chain, pinocchio, CasADi and the
    URDF (a fixed joint from `world`); turned on its side, the arm's vertical joint becomes horizontal and holds the
    hand-derived gravity torque (as `test_gravity_points_down`)."""
    text = "base-up > X5-9 > link-0.50 > X5-9 > tool"
    B = _pose(_Ry(math.pi / 2) @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), (1.0, -0.5, 0.3))
    robot = Robot(Arrangement.parse(hebi11, text), B)
    check = urdf_check(robot)
    urdf = robot.urdf()
    assert '<link name="world"/>' in urdf and '<joint name="base_placement" type="fixed">' in urdf
    for q in [np.zeros(2)] + [rng.uniform(-math.pi, math.pi, 2) for _ in range(10)]:
        expected = B @ CASES[text](*q)
        np.testing.assert_allclose(robot.fk(q), expected, atol=1e-12)
        np.testing.assert_allclose(robot.chain.fk(q), expected, atol=1e-12)
        np.testing.assert_allclose(casadi_pose(casadi_fk, robot, q)[0], expected, atol=1e-12)
        np.testing.assert_allclose(check.tip_pose(q), expected, atol=1e-12)
    assert robot.chain.reach == pytest.approx(Robot(robot.arrangement).chain.reach, abs=1e-12)
    # one joint, axis turned from vertical to world x by Ry(pi/2): at q = pi/2 the link lies along world y
    side = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > tool"), _pose(_Ry(math.pi / 2)))
    lever_mass = 0.399 * 0.25 + 0.1 * 0.5
    for tau in (side.gravity_torques([math.pi / 2]), urdf_check(side).gravity([math.pi / 2])):
        assert abs(tau[0]) == pytest.approx(9.81 * lever_mass, rel=1e-9)
    assert Robot(side.arrangement).gravity_torques([math.pi / 2]) == pytest.approx([0.0], abs=1e-12)


def _urdf_collides_with_box(path, q, center, size) -> bool:
    """From the URDF file alone: pinocchio places its collision shapes, coal tests each against the box."""
    import coal
    model = pin.buildModelFromUrdf(str(path))
    geom = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION)
    data, gdata = model.createData(), pin.GeometryData(geom)
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    pin.updateGeometryPlacements(model, data, geom, gdata)
    box, tf = coal.Box(*size), coal.Transform3s()
    tf.setTranslation(np.asarray(center, dtype=float))
    hits = 0
    for obj, M in zip(geom.geometryObjects, gdata.oMg):
        t = coal.Transform3s()
        t.setRotation(np.array(M.rotation))
        t.setTranslation(np.array(M.translation))
        hits += coal.collide(obj.geometry, t, box, tf, coal.CollisionRequest(), coal.CollisionResult()) > 0
    return hits > 0


def test_robot_at_a_base_pose_behind_a_wall_collides_there_not_at_the_origin(hebi11, ik_stack, tmp_path):
    from modsyn import Box, Target, Task
    wall_c, wall_s = (1.2, 0.0, 0.1), (0.05, 2.0, 2.0)
    wall = Box(wall_c, wall_s)
    a = Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > tool")
    B = _pose(p=(1.5, 0.0, 0.0))                  # 0.3 m behind the wall
    at_base, at_origin = Robot(a, B), Robot(a)
    q = np.array([math.pi, 0.0])                  # the link points along -x: through the wall, from the base
    for robot, expected in ((at_base, True), (at_origin, False)):
        path = tmp_path / f"{expected}.urdf"
        robot.export_urdf(path)
        assert _urdf_collides_with_box(path, q, wall_c, wall_s) is expected
        assert robot.collision_checker((wall,)).collides(q) is expected
    # the evaluators put the robot at the task's base: a target behind the wall is reached with the arm on its side
    # of the wall; the same target without the base pose (0.5 m reach at the origin) is out of reach
    T = at_base.fk([0.0, 0.0])                    # link along +x, away from the wall
    task = Task((Target(T[:3, 3], T[:3, 2]),), boxes=(wall,), base=B)
    ev = ik_stack.evaluate(a, task)
    assert ev.feasible
    path = tmp_path / "placed.urdf"
    Robot(a, task.base).export_urdf(path)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    pin.framesForwardKinematics(model, data, ev.targets[0].joint_angles)
    assert np.linalg.norm(data.oMf[model.getFrameId("tip")].translation - T[:3, 3]) <= task.eps_p
    assert not _urdf_collides_with_box(path, ev.targets[0].joint_angles, wall_c, wall_s)
    from dataclasses import replace
    assert not ik_stack.evaluate(a, replace(task, base=None)).feasible


def test_task_in_base_frame_is_the_same_task_seen_from_the_base(hebi11):
    """A robot at the origin in `task.in_base_frame()` meets the same errors and collisions as the robot at the
    base in `task`, configuration by configuration."""
    from modsyn import Box, Grid, Target, Task
    from modsyn.obstacles import Cylinder, Sphere
    a = Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > link-0.25-twist > X5-9 > tool")
    B = _pose(_Ry(0.4) @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]), (0.3, -0.2, 0.1))
    placed, origin = Robot(a, B), Robot(a)
    rng = np.random.default_rng(4)
    targets = []
    for _ in range(3):
        T = placed.fk(rng.uniform(-math.pi, math.pi, 3))
        targets.append(Target(T[:3, 3], orientation=T[:3, :3]))
    task = Task(tuple(targets), Grid(occupied=((3, 2, 2), (2, 3, 3))), (Box((0.5, 0.5, 0.0), (0.1, 0.3, 0.2)),),
                base=B, spheres=(Sphere((0.2, 0.4, 0.3), 0.1),), cylinders=(Cylinder((0.0, -0.5, 0.2), 0.05, 0.5),))
    local = task.in_base_frame()
    assert local.base is None and len(local.obstacles) == len(task.obstacles) == 5
    assert local.in_base_frame() is local and task.in_base_frame() is local
    far, near = placed.collision_checker(task.obstacles), origin.collision_checker(local.obstacles)
    hits = 0
    for q in rng.uniform(-math.pi, math.pi, (200, 3)):
        for t, tl in zip(task.targets, local.targets):
            np.testing.assert_allclose(t.errors(placed.fk(q)), tl.errors(origin.fk(q)), atol=1e-12)
        assert far.collides(q) == near.collides(q)
        hits += far.collides(q)
    assert 0 < hits < 200
