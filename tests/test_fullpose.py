"""Full-pose targets (position + orientation, angular tolerance in rad): read from task files as a rotation matrix or a
quaternion, reached by casadi-ik when made by FK of a known arm (orientation error re-checked from the exported URDF
with pinocchio), and not reached when the orientation is off by twice the tolerance (brute force over the joint
space of a 2-joint arm shows that no configuration reaches it)."""
from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from modsyn import Arrangement, Robot, Target, Task
from modsyn.arrangement import random_arrangement
from modsyn.task import TaskError

from conftest import fk_targets

EPS_P, EPS_R = 0.001, math.radians(0.5)   # the Whitman2020 CoBRA tolerances: +-1 mm, 0.5 deg


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def urdf_model(robot, tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text(robot.urdf())
    model = pin.buildModelFromUrdf(str(path))
    return model, model.createData(), model.getFrameId("tip")


def urdf_tip(model, data, tip, q):
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[tip].homogeneous.copy()


def test_target_file_forms():
    R = Rz(0.3) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])   # Rz(0.3) Rx(pi/2)
    # quaternion [w, x, y, z] of the same rotation: Rz(0.3) Rx(pi/2) = (cos .15, 0, 0, sin .15) (cos pi/4, sin pi/4, 0, 0)
    a, b = math.cos(0.15), math.sin(0.15)
    c = math.cos(math.pi / 4)
    quat = [a * c, a * c, b * c, b * c]
    base = {"name": "t", "tolerance": {"position": EPS_P, "orientation": EPS_R}}
    by_matrix = Task.from_dict({**base, "targets": [{"position": [0.3, 0, 0.2], "orientation": R.tolist()}]})
    by_quat = Task.from_dict({**base, "targets": [{"position": [0.3, 0, 0.2], "quaternion": quat}]})
    for task in (by_matrix, by_quat):
        t = task.targets[0]
        assert t.full_pose and np.abs(t.orientation - R).max() < 1e-12
        # the DQN input stays [p, n], n the orientation's z axis
        assert np.abs(task.target_array[0] - [0.3, 0, 0.2, *R[:, 2]]).max() < 1e-12
        assert task.eps_r == EPS_R
    again = Task.from_dict(json.loads(json.dumps(by_matrix.to_dict())))
    assert again.to_dict() == by_matrix.to_dict()
    assert np.array_equal(again.targets[0].orientation, by_matrix.targets[0].orientation)
    # a position + axis target stays one, and writes no orientation
    plain = Task.from_dict({"targets": [{"position": [0.3, 0, 0.2], "axis": [0, 0, 1]}]})
    assert not plain.targets[0].full_pose and "orientation" not in plain.to_dict()["targets"][0]
    assert "orientation" not in plain.to_dict()["tolerance"]
    for target, field in [({"position": [0, 0, 0.3], "orientation": R.tolist(), "axis": [0, 0, 1]}, "targets[0].axis"),
                          ({"position": [0, 0, 0.3], "orientation": (2 * R).tolist()}, "targets[0].orientation"),
                          ({"position": [0, 0, 0.3], "orientation": np.diag([1, 1, -1.0]).tolist()},
                           "targets[0].orientation"),
                          ({"position": [0, 0, 0.3], "quaternion": [0, 0, 0, 0]}, "targets[0].quaternion"),
                          ({"position": [0, 0, 0.3], "quaternion": [1, 0, 0]}, "targets[0].quaternion"),
                          ({"position": [0, 0, 0.3]}, "targets[0].axis")]:
        with pytest.raises(TaskError) as e:
            Task.from_dict({"targets": [target]})
        assert e.value.field == field


def test_errors_and_reach_rule():
    R = Rz(0.2)
    t = Target([0.1, 0.2, 0.3], orientation=R)
    task = Task((t,), eps_p=EPS_P, eps_r=EPS_R)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R @ Rz(0.8 * EPS_R), [0.1, 0.2, 0.3 + 0.9 * EPS_P]
    ep, ea, er = t.errors(T)
    assert ep == pytest.approx(0.9 * EPS_P) and er == pytest.approx(0.8 * EPS_R, rel=1e-9) and ea == pytest.approx(0)
    assert task.reached(t, T)
    T[:3, :3] = R @ Rz(1.2 * EPS_R)  # a roll about the tool axis: the axis is exact, the orientation is not
    assert t.errors(T)[1] == pytest.approx(0, abs=1e-15) and not task.reached(t, T)
    assert task.reached(Target(t.position, t.axis), T)   # the same target without its orientation is reached


@pytest.fixture(scope="module")
def arm6(reg):
    rng = np.random.default_rng(12)
    return random_arrangement(reg.module_set("hebi-11"), rng, n_joints=6)


def test_full_pose_fk_targets_are_reached_and_rechecked_from_urdf(arm6, ik_stack, tmp_path):
    robot = Robot(arm6)
    rng = np.random.default_rng(5)
    _, angles = fk_targets(robot, rng, 4)
    targets = [Target(T[:3, 3].copy(), orientation=T[:3, :3].copy()) for T in (robot.fk(q) for q in angles)]
    task = Task(tuple(targets), eps_p=EPS_P, eps_r=EPS_R, restarts=32)
    ev = ik_stack.evaluate(robot, task)
    model, data, tip = urdf_model(robot, tmp_path)
    for t, r in zip(task.targets, ev.targets):
        assert r.reached, r
        T = urdf_tip(model, data, tip, r.joint_angles)
        angle = float(np.linalg.norm(pin.log3(t.orientation.T @ T[:3, :3])))
        assert angle <= EPS_R and np.linalg.norm(T[:3, 3] - t.position) <= EPS_P
        assert r.orientation_error == pytest.approx(angle, abs=1e-9)
        d = r.to_dict()
        assert d["orientation_error"] == pytest.approx(angle, abs=1e-9)


def _brute_force_min_orientation_error(model, target, eps_p, coarse=0.01, fine=0.0005):
    """min over every configuration of a 2-joint URDF model within eps_p of the target position of the geodesic
    orientation error, as a certified lower bound: FK in numpy from the URDF's joint placements (both joints revolute
    about their z), a coarse grid over the joint ranges, then a fine grid over the coarse cells that can hold a
    configuration within eps_p. Joint steps d1, d2 move the tip by at most (|d1| + |d2|) lever (lever: the sum of
    the placement offsets after joint 1) and turn the tool by at most |d1| + |d2|."""
    assert model.nq == 2
    M = [model.jointPlacements[j].homogeneous for j in (1, 2)]
    fid = model.getFrameId("tip")
    F = model.frames[fid].placement.homogeneous
    lever = np.linalg.norm(M[1][:3, 3]) + np.linalg.norm(F[:3, 3])
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit

    def rz(q):
        c, s = np.cos(q), np.sin(q)
        R = np.zeros((len(q), 4, 4))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2], R[:, 3, 3] = c, -s, s, c, 1, 1
        return R

    def fk(Q):
        return M[0] @ rz(Q[:, 0]) @ M[1] @ rz(Q[:, 1]) @ F

    def grid(a0, a1, b0, b1, d):
        g = np.stack(np.meshgrid(np.arange(a0, a1 + d, d), np.arange(b0, b1 + d, d), indexing="ij"), -1)
        return g.reshape(-1, 2)

    G = grid(lo[0], hi[0], lo[1], hi[1], coarse)
    ep = np.linalg.norm(fk(G)[:, :3, 3] - target.position, axis=1)
    cells = G[ep <= eps_p + lever * coarse * 2]
    best = math.inf
    for c in cells:
        Q = grid(c[0] - coarse, c[0] + coarse, c[1] - coarse, c[1] + coarse, fine)
        T = fk(Q)
        near = np.linalg.norm(T[:, :3, 3] - target.position, axis=1) <= eps_p + lever * fine
        if near.any():
            cos = (np.einsum("ij,nij->n", target.orientation, T[near, :3, :3]) - 1) / 2
            best = min(best, float(np.arccos(np.clip(cos, -1, 1)).min()) - fine)
    return best, len(cells)


def test_orientation_off_by_twice_the_tolerance_is_not_reached(hebi11, ik_stack, tmp_path):
    robot = Robot(Arrangement.parse(hebi11, "base-side > X5-9 > link-0.50 > X5-9 > link-0.25 > tool"))
    q0 = np.array([0.7, -1.1])
    T = robot.fk(q0)
    exact = Target(T[:3, 3].copy(), orientation=T[:3, :3].copy())
    rolled = Target(T[:3, 3].copy(), orientation=T[:3, :3] @ Rz(2 * EPS_R))    # same tool axis, rolled about it
    tilted = Target(T[:3, 3].copy(), orientation=T[:3, :3] @ np.array(
        [[1, 0, 0], [0, math.cos(2 * EPS_R), -math.sin(2 * EPS_R)], [0, math.sin(2 * EPS_R), math.cos(2 * EPS_R)]]))
    task = Task((exact, rolled, tilted, Target(rolled.position, rolled.axis)), eps_p=EPS_P, eps_r=EPS_R, restarts=32)
    ev = ik_stack.evaluate(robot, task)
    assert [r.reached for r in ev.targets] == [True, False, False, True]
    assert [r.failure for r in ev.targets[1:3]] == ["unreachable", "unreachable"]
    model, _, _ = urdf_model(robot, tmp_path)
    for t in (rolled, tilted):
        bound, n_cells = _brute_force_min_orientation_error(model, t, EPS_P)
        print(f"brute force: orientation error >= {bound:.5f} rad within {EPS_P} m ({n_cells} coarse cells)")
        assert n_cells > 0 and bound > EPS_R   # no configuration of the arm reaches it
    bound, _ = _brute_force_min_orientation_error(model, exact, EPS_P)
    assert bound <= 0.0   # the check itself finds the pose that is there
