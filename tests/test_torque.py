"""The `torque` evaluator (after `casadi-ik`, on hebi-16-torque): static gravity torques against the actuators' peak
torques, cross-checked with hand computations and with a pinocchio model parsed from the exported URDF."""
from __future__ import annotations

import math

import numpy as np
import pytest

from modsyn import Arrangement, Robot, Target, Task
from modsyn.arrangement import random_arrangement
from modsyn.evaluation import EvaluatorStack

from conftest import G, verify

PEAK = {"X5-9": 13.0, "X8-16": 38.0}
HEIGHT = {"X5-9": 0.03105, "X8-16": 0.0451}
LINK_MASS = 0.4 * 0.50 + 0.199
X5_MASS = 0.360
X5_COM = (-0.0142, -0.0031)   # in-plane part (x, y) of the X5 centre of mass, in its input frame
TOOL_MASS = 0.1


def arm(shoulder: str) -> str:
    """Three parallel horizontal joints (base-side turns the first axis to +x): a planar arm in the y-z plane."""
    return f"base-side > {shoulder} > link-0.50 > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"


def tip_x(shoulder: str) -> float:
    """Every offset along the joint axes: actuator heights, link caps d (1 + cos 0) = 0.04, the tool's 0.05."""
    return HEIGHT[shoulder] + 2 * HEIGHT["X5-9"] + 3 * 0.04 + 0.05


def hand_torques(q, payload=0.0) -> np.ndarray:
    """Holding torques of the planar arm by hand: tau_j = g * sum over masses distal to joint j of m (y - y_j).

    With base-side, a frame at in-plane angle phi (the sum of the joint angles before it) has its x axis along world
    (0, sin phi, -cos phi) and its y axis along (0, cos phi, sin phi); so a point (u, v, w) of that frame lies at world
    y = y0 + u sin phi + v cos phi. The shoulder actuator's own mass sits before joint 1 and loads no joint.
    """
    phi = np.cumsum(q)
    masses = []   # (mass, world y)
    y = 0.0
    joint_y = []
    for k in range(3):
        joint_y.append(y)
        s, c = math.sin(phi[k]), math.cos(phi[k])
        masses.append((LINK_MASS, y + 0.25 * s))          # link COM (e/2, 0, d)
        y = y + 0.50 * s                                    # link output (e, 0, 2d)
        if k < 2:
            masses.append((X5_MASS, y + X5_COM[0] * s + X5_COM[1] * c))
    masses.append((TOOL_MASS, y))                            # tool COM on the tool axis, over the link output
    if payload:
        masses.append((payload, y))                          # payload at the tip
    tau = np.zeros(3)
    for j in range(3):
        # masses distal to joint j: link j onwards (each joint's actuator mass is before its joint)
        first = 2 * j
        tau[j] = G * sum(m * (yy - joint_y[j]) for m, yy in masses[first:])
    return tau


def test_hand_torques_of_the_stretched_arm():
    """The closed form at the horizontal stretched pose, as plain numbers."""
    tau = hand_torques([math.pi / 2, 0, 0])
    # joint 1: links at 0.25, 0.75, 1.25; X5s at 0.5 - 0.0142 and 1.0 - 0.0142; tool at 1.5
    assert tau[0] == pytest.approx(9.81 * (0.399 * 2.25 + 0.36 * 1.4716 + 0.1 * 1.5))
    assert tau[0] == pytest.approx(15.4755, abs=1e-3)
    assert tau[1] == pytest.approx(9.81 * (0.399 * 1.0 + 0.36 * 0.4858 + 0.1 * 1.0))
    assert tau[2] == pytest.approx(9.81 * (0.399 * 0.25 + 0.1 * 0.5))


@pytest.mark.parametrize("shoulder", ["X5-9", "X8-16"])
def test_hand_torques_equal_pinocchio_and_urdf(shoulder, hebi16, rng, urdf_check):
    robot = Robot(Arrangement.parse(hebi16, arm(shoulder)))
    check = urdf_check(robot)
    for q in [np.array([math.pi / 2, 0, 0]), np.array([-math.pi / 2, 0.3, -0.2])] + \
             [rng.uniform(-math.pi, math.pi, 3) for _ in range(10)]:
        expected = hand_torques(q)
        np.testing.assert_allclose(robot.gravity_torques(q), expected, atol=1e-9)
        np.testing.assert_allclose(check.gravity(q), expected, atol=1e-9)
        for payload in (0.5, 1.0):
            np.testing.assert_allclose(robot.gravity_torques(q, payload), hand_torques(q, payload), atol=1e-9)


def stretched_task(shoulder: str, payload=0.0) -> Task:
    """A target 5 mm short of full horizontal extension (3 x 0.5 m along +y), tool axis along the joint axes."""
    return Task((Target([tip_x(shoulder), 1.495, 0.0], [1, 0, 0]),), payload=payload)


@pytest.fixture
def torque_stack(reg):
    return EvaluatorStack([reg.evaluator("casadi-ik"), reg.evaluator("torque")])


def test_long_x5_arm_fails_the_torque_check(hebi16, reg, torque_stack, urdf_check):
    robot = Robot(Arrangement.parse(hebi16, arm("X5-9")))
    task = stretched_task("X5-9")
    # the pose alone is reachable ...
    ik_only = EvaluatorStack([reg.evaluator("casadi-ik")]).evaluate(robot, task)
    assert ik_only.targets[0].reached
    # ... but the shoulder cannot hold it
    ev = torque_stack.evaluate(robot, task)
    assert ev.evaluators == ("casadi-ik", "torque")
    r = ev.targets[0]
    assert not r.reached and r.failure == "torque" and not ev.feasible
    tau = np.asarray(r.torques)
    assert abs(tau[0]) > 13.0
    assert abs(tau[0]) == pytest.approx(15.4755, abs=0.25)   # near the stretched pose
    np.testing.assert_allclose(tau, hand_torques(r.joint_angles), atol=1e-9)
    check = urdf_check(robot)
    np.testing.assert_allclose(tau, check.gravity(r.joint_angles), atol=1e-9)
    # the failing pose is a real pose solution
    ep, ea = check.errors(r.joint_angles, task.targets[0])
    assert ep <= task.eps_p and ea <= task.eps_n


def test_same_arm_with_x8_shoulder_passes(hebi16, torque_stack, urdf_check):
    robot = Robot(Arrangement.parse(hebi16, arm("X8-16")))
    task = stretched_task("X8-16")
    ev = torque_stack.evaluate(robot, task)
    check = urdf_check(robot)
    verify(check, task, ev, ("torque",))
    r = ev.targets[0]
    assert r.reached and ev.feasible
    tau = np.asarray(r.torques)
    assert abs(tau[0]) == pytest.approx(15.4755, abs=0.25)
    assert abs(tau[0]) <= 38.0 and abs(tau[1]) <= 13.0 and abs(tau[2]) <= 13.0
    np.testing.assert_allclose(tau, hand_torques(r.joint_angles), atol=1e-9)
    np.testing.assert_allclose(tau, check.gravity(r.joint_angles), atol=1e-9)
    # cost with the heavier shoulder, eq. (5) by hand
    mass = 0.5 + 2 * 0.36 + 3 * 0.399 + 0.1
    assert ev.cost == pytest.approx(0.025 * 3 + 0.1 * mass)


def test_payload_loads_the_elbow(hebi16, torque_stack):
    """X8 shoulder, payload at the tip: 0.5 kg leaves joint 2 under 13 Nm (about 11.5), 1 kg does not (about 16.4)."""
    robot = Robot(Arrangement.parse(hebi16, arm("X8-16")))
    ev = torque_stack.evaluate(robot, stretched_task("X8-16", payload=0.5))
    r = ev.targets[0]
    assert r.reached
    np.testing.assert_allclose(r.torques, hand_torques(r.joint_angles, 0.5), atol=1e-9)
    assert abs(r.torques[1]) == pytest.approx(9.81 * (0.399 + 0.36 * 0.4858 + 0.1 + 0.5), abs=0.2)
    ev = torque_stack.evaluate(robot, stretched_task("X8-16", payload=1.0))
    r = ev.targets[0]
    assert not r.reached and r.failure == "torque"
    assert abs(r.torques[1]) > 13.0
    assert abs(r.torques[0]) <= 38.0
    np.testing.assert_allclose(r.torques, hand_torques(r.joint_angles, 1.0), atol=1e-9)


def test_torque_claims_on_random_arrangements(hebi16, torque_stack, rng, fk_targets, urdf_check):
    """Every reported torque is the URDF model's gravity torque at the reported angles; reached targets are within
    the reference's peak torques; torque failures exceed one."""
    for _ in range(12):
        a = random_arrangement(hebi16, rng, n_joints=int(rng.integers(2, 7)))
        robot = Robot(a)
        targets, _ = fk_targets(robot, rng, 6)
        task = Task(tuple(targets))
        ev = torque_stack.evaluate(robot, task)
        check = urdf_check(robot)
        verify(check, task, ev, ("torque",))
        limit = np.array([PEAK[n] for n in a.names if n in PEAK])
        for r in ev.targets:
            tau = np.asarray(r.torques)
            np.testing.assert_allclose(tau, check.gravity(r.joint_angles), atol=1e-9)
            if r.reached:
                assert np.all(np.abs(tau) <= limit + 1e-9)
            if r.failure == "torque":
                assert np.any(np.abs(tau) > limit)


def test_torque_needs_an_ik_evaluator_before_it(hebi16, reg):
    robot = Robot(Arrangement.parse(hebi16, arm("X8-16")))
    with pytest.raises(ValueError, match="casadi-ik"):
        EvaluatorStack([reg.evaluator("torque")]).evaluate(robot, stretched_task("X8-16"))


def test_the_ik_keeps_looking_for_a_solution_within_torque_limits(hebi16, reg, torque_stack, urdf_check):
    """The torque check is a pose check: the stack hands it to the IK, which picks, of a target's solutions, one
    within torque limits. On this robot the IK's first collision-free solution of target 1 overloads an actuator and
    none of the solutions found with it is within limits, so the IK's answer checked afterwards (the torque evaluator
    alone, walking those alternatives) fails the target by torque; with the check inside, the IK keeps iterating and
    reaches it at a real pose solution within the reference's peak torques (the exported URDF's model)."""
    a = Arrangement.parse(hebi16, "base-down > X5-9 > link-0.50-twist > X5-9 > link-0.25-twist > X5-9 > link-0.375 > "
                                  "X5-9 > link-0.375-twist > X5-9 > link-0.50 > X8-16 > tool")
    task = Task((Target([0.0238, 0.5431, 0.7845], [-0.3534, 0.1, 0.9301]),
                 Target([-0.7231, 0.6604, 0.4655], [0.9951, -0.0245, -0.0955]),
                 Target([0.0907, -0.2776, -0.8834], [0.5282, -0.8481, 0.041])))
    robot = Robot(a)
    ik, torque = reg.evaluator("casadi-ik"), reg.evaluator("torque")
    after = torque.evaluate(robot, task, ik.evaluate(robot, task))
    assert after.targets[1].failure == "torque"
    # casadi-ik's pose_checks=false is that old behaviour, in a stack
    off = EvaluatorStack([reg.evaluator("casadi-ik", pose_checks=False), torque]).evaluate(robot, task)
    assert [t.failure for t in off.targets] == [t.failure for t in after.targets]
    ev = torque_stack.evaluate(robot, task)
    check = urdf_check(robot)
    verify(check, task, ev, ("torque",))
    limit = np.array([PEAK[n] for n in a.names if n in PEAK])
    r = ev.targets[1]
    assert r.reached
    assert np.all(np.abs(check.gravity(r.joint_angles)) <= limit)
    # training's batched evaluations and a verdict-only evaluation agree
    assert torque_stack.evaluate_many([(robot, task)])[0].targets[1].reached
    assert torque_stack.evaluate(robot, task, fail_fast=[1, 0, 2]).feasible == ev.feasible
    # no target reached before is lost: the IK's first answers are among those it now tests
    assert all(n.reached for o, n in zip(after.targets, ev.targets) if o.reached)
    # a target whose every solution is overloaded fails by torque, as before
    stretched = torque_stack.evaluate(Robot(Arrangement.parse(hebi16, arm("X5-9"))), stretched_task("X5-9"))
    assert stretched.targets[0].failure == "torque"
