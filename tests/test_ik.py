"""The `casadi-ik` evaluator: FK-generated targets are reached, and every "reached" is true when checked independently
with a pinocchio + coal model parsed from the exported URDF."""
from __future__ import annotations

import math

import numpy as np
import pytest

from modsyn import Arrangement, Box, Grid, Robot, Target, Task
from modsyn.arrangement import random_arrangement
from modsyn.evaluation import EvaluatorStack

from conftest import hand_length, verify

BASE_VOXEL = (2, 2, 2)  # the default grid's voxel holding the origin: floor((0 + 0.625) / 0.25) = 2


def test_fk_targets_are_reached_and_every_reached_is_true(hebi11, ik_stack, rng, fk_targets, urdf_check):
    total = reached = 0
    free = [v for v in np.ndindex(5, 5, 5) if v != BASE_VOXEL]
    for _ in range(50):
        a = random_arrangement(hebi11, rng, n_joints=int(rng.integers(3, 8)))
        robot = Robot(a)
        occupied = [free[i] for i in rng.choice(len(free), int(rng.integers(0, 4)), replace=False)]
        grid = Grid(occupied=tuple(occupied))
        obstacles = tuple(grid.voxel_box(v) for v in grid.occupied)
        targets, _ = fk_targets(robot, rng, 10, obstacles)
        task = Task(tuple(targets), grid=grid)
        ev = ik_stack.evaluate(robot, task)
        assert ev.arrangement == a and ev.evaluators == ("casadi-ik",)
        assert ev.feasible == all(r.reached for r in ev.targets)
        assert ev.cost == pytest.approx(0.025 * a.n_joints + 0.1 * a.mass)
        reached += verify(urdf_check(robot, obstacles), task, ev)
        total += len(targets)
    assert ik_stack.evaluations == 50
    print(f"\ncasadi-ik reached {reached}/{total} = {reached / total:.3f} of FK-generated targets")
    assert reached / total >= 0.95


def test_free_boxes_are_collision_geometry(hebi11, ik_stack, rng, fk_targets, urdf_check):
    """Not grid-aligned boxes, a few per task, thin and large: claims stay true."""
    total = reached = 0
    for _ in range(10):
        a = random_arrangement(hebi11, rng, n_joints=int(rng.integers(3, 7)))
        robot = Robot(a)
        boxes = []
        while len(boxes) < 3:
            c = rng.uniform(-0.8, 0.8, 3)
            if np.linalg.norm(c) > 0.3:
                boxes.append(Box(c, rng.uniform(0.02, 0.4, 3)))
        targets, _ = fk_targets(robot, rng, 10, tuple(boxes))
        task = Task(tuple(targets), boxes=tuple(boxes))
        ev = ik_stack.evaluate(robot, task)
        reached += verify(urdf_check(robot, task.obstacles), task, ev)
        total += len(targets)
    assert reached / total >= 0.85  # claims are the point here; measured 0.91-0.97 over seeds


def test_target_beyond_total_length_is_unreachable(hebi11, ik_stack, rng, urdf_check):
    for _ in range(8):
        a = random_arrangement(hebi11, rng, n_joints=int(rng.integers(1, 8)))
        robot = Robot(a)
        length = hand_length(a)
        targets = []
        for _ in range(4):
            d = rng.normal(size=3)
            targets.append(Target(1.05 * length * d / np.linalg.norm(d), rng.normal(size=3)))
        task = Task(tuple(targets))
        ev = ik_stack.evaluate(robot, task)
        verify(urdf_check(robot), task, ev)
        assert not ev.feasible
        for r in ev.targets:
            assert not r.reached and r.failure == "unreachable"
            assert r.position_error >= 0.05 * length - 1e-9


def test_wall_is_not_passed_through(hebi11, ik_stack, urdf_check):
    """A 2-link arm whose joints are all vertical; a thick wall across the whole workspace at x in [0.2, 0.3] separates
    the base from the target, so every pose solution passes through it."""
    robot = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"))
    z = 2 * 0.03105 + 2 * 0.04 + 0.05            # the tip height of this arm, whatever the joint angles
    target = Target([0.6, 0.1, z], [0, 0, 1])
    open_task = Task((target,))
    ev = ik_stack.evaluate(robot, open_task)
    assert ev.targets[0].reached                  # reachable without the wall
    wall = Box([0.25, 0, 0], [0.1, 4.0, 4.0])
    walled = Task.from_dict({"targets": [target.to_dict()],
                             "obstacles": {"boxes": [wall.to_dict()]}})
    check = urdf_check(robot, walled.obstacles)
    ev = ik_stack.evaluate(robot, walled)
    verify(check, walled, ev)
    r = ev.targets[0]
    assert not r.reached
    assert r.failure in ("collision", "unreachable")
    # the same wall as a voxelised obstacle (x voxel i = 3 spans [0.125, 0.375]) blocks too
    grid_wall = Grid(occupied=tuple((3, j, k) for j in range(5) for k in range(5)))
    voxel_task = Task((target,), grid=grid_wall)
    ev = ik_stack.evaluate(robot, voxel_task)
    verify(urdf_check(robot, voxel_task.obstacles), voxel_task, ev)
    assert not ev.targets[0].reached


def test_obstacle_forces_the_other_elbow(hebi11, ik_stack, urdf_check):
    """A planar 2R arm has two pose solutions for a target inside its workspace (elbow left and right). A box over one
    elbow leaves only the other: the target is reached, and the reported solution is the free elbow."""
    robot = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"))
    z = 2 * 0.03105 + 2 * 0.04 + 0.05
    target = Target([0.7, 0.0, z], [0, 0, 1])
    # by hand: law of cosines, |p| = 0.7 = 2 * 0.5 cos(q1) -> q1 = +-acos(0.7), elbow at 0.5 (cos q1, sin q1)
    q1 = math.acos(0.7)
    elbow_left = np.array([0.5 * math.cos(q1), 0.5 * math.sin(q1)])
    blocker = Box([elbow_left[0], elbow_left[1], z - 0.05], [0.12, 0.12, 0.3])
    task = Task((target,), boxes=(blocker,))
    ev = ik_stack.evaluate(robot, task)
    verify(urdf_check(robot, task.obstacles), task, ev)
    r = ev.targets[0]
    assert r.reached
    assert r.joint_angles[0] == pytest.approx(-q1, abs=0.05)   # the elbow on the -y side
    assert r.joint_angles[1] == pytest.approx(2 * q1, abs=0.05)


def test_results_do_not_depend_on_evaluation_order(hebi11, reg, rng, fk_targets):
    """Restarts are seeded from the arrangement: the same robot on the same task gives the same answer."""
    a = random_arrangement(hebi11, rng, n_joints=5)
    b = random_arrangement(hebi11, rng, n_joints=4)
    targets, _ = fk_targets(Robot(a), rng, 5)
    task = Task(tuple(targets))
    s1 = EvaluatorStack([reg.evaluator("casadi-ik")])
    s2 = EvaluatorStack([reg.evaluator("casadi-ik")])
    first = s1.evaluate(a, task)
    s2.evaluate(b, task)
    second = s2.evaluate(a, task)
    assert [r.reached for r in first.targets] == [r.reached for r in second.targets]
    for x, y in zip(first.targets, second.targets):
        np.testing.assert_array_equal(x.joint_angles, y.joint_angles)
    assert s2.evaluations == 2


def test_unknown_evaluator_option_refused(reg):
    with pytest.raises(LookupError, match="unknown option"):
        reg.evaluator("casadi-ik", iteration=5)
    with pytest.raises(LookupError, match="unknown evaluator 'nope'"):
        reg.evaluator("nope")


# -- spheres, cylinders and turned boxes -----------------------------------------------------------------------------
def _raw_coal(kind, center, dims, R=np.eye(3)):
    """The obstacle as coal geometry built here from its numbers (not from modsyn's obstacle values)."""
    import coal
    shape = {"sphere": lambda: coal.Sphere(dims[0]), "cylinder": lambda: coal.Cylinder(dims[0], dims[1]),
             "box": lambda: coal.Box(*dims)}[kind]()
    tf = coal.Transform3s()
    tf.setRotation(np.array(R, dtype=float))
    tf.setTranslation(np.array(center, dtype=float))
    return shape, tf


def _Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


# each blocks a disc of radius >= 0.06 around the elbow at the arm's height
BLOCKERS = {
    "sphere": lambda c: ({"spheres": [{"center": c, "radius": 0.08}]}, ("sphere", (0.08,), np.eye(3))),
    "cylinder": lambda c: ({"cylinders": [{"center": c, "radius": 0.06, "length": 0.3}]},
                           ("cylinder", (0.06, 0.3), np.eye(3))),
    "cylinder-tilted": lambda c: ({"cylinders": [{"center": c, "radius": 0.06, "length": 0.3, "axis": [1, 1, 1]}]},
                                  None),
    "turned-box": lambda c: ({"boxes": [{"center": c, "size": [0.12, 0.12, 0.3], "orientation": _Rz(0.7).tolist()}]},
                             ("box", (0.12, 0.12, 0.3), _Rz(0.7))),
}


@pytest.mark.parametrize("kind", list(BLOCKERS))
def test_sphere_cylinder_and_turned_box_force_the_other_elbow(kind, hebi11, ik_stack, urdf_check):
    """As `test_obstacle_forces_the_other_elbow`, with each obstacle shape from a task file: over the left elbow it
    leaves the right one; over both elbows the target is not reached. Claims re-checked from the URDF with coal
    shapes built from the file's numbers."""
    robot = Robot(Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > link-0.50 > tool"))
    z = 2 * 0.03105 + 2 * 0.04 + 0.05
    q1 = math.acos(0.7)
    elbows = [[0.5 * math.cos(q1), s * 0.5 * math.sin(q1), z - 0.05] for s in (1, -1)]
    target = {"position": [0.7, 0.0, z], "axis": [0, 0, 1]}
    obstacles, raw = BLOCKERS[kind](elbows[0])
    task = Task.from_dict({"targets": [target], "obstacles": obstacles})
    if raw is None:  # the tilted cylinder: its axis (1, 1, 1) / sqrt(3) as the z column of a rotation built by hand
        z_ax = np.ones(3) / math.sqrt(3)
        x_ax = np.array([1.0, -1.0, 0.0]) / math.sqrt(2)
        raw = ("cylinder", (0.06, 0.3), np.column_stack([x_ax, np.cross(z_ax, x_ax), z_ax]))
    check = urdf_check(robot)
    check.obstacles = [_raw_coal(raw[0], elbows[0], raw[1], raw[2])]
    ev = ik_stack.evaluate(robot, task)
    verify(check, task, ev)
    r = ev.targets[0]
    assert r.reached
    assert r.joint_angles[0] == pytest.approx(-q1, abs=0.05) and r.joint_angles[1] == pytest.approx(2 * q1, abs=0.05)
    # the same shape over the other elbow too: every pose solution collides
    both = {k: v + BLOCKERS[kind](elbows[1])[0][k] for k, v in obstacles.items()}
    task2 = Task.from_dict({"targets": [target], "obstacles": both})
    check.obstacles = [_raw_coal(raw[0], e, raw[1], raw[2]) for e in elbows]
    ev = ik_stack.evaluate(robot, task2)
    verify(check, task2, ev)
    assert not ev.targets[0].reached and ev.targets[0].failure == "collision"
    assert len(task2.obstacles) == 2 and {o.kind for o in task2.obstacles} == {raw[0]}


def test_obstacle_values_interface():
    """What an occupancy encoding reads: kind, center, rotation, size, placement, coal(), contains()."""
    import coal
    task = Task.from_dict({"targets": [{"position": [0.5, 0, 0], "axis": [0, 0, 1]}],
                           "obstacles": {"spheres": [{"center": [0, 0.5, 0], "radius": 0.1}],
                                         "cylinders": [{"center": [0, -0.5, 0], "radius": 0.1, "length": 0.4,
                                                        "axis": [1, 0, 0]}],
                                         "boxes": [{"center": [0, 0, 0.5], "size": [0.2, 0.1, 0.1],
                                                    "quaternion": [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]}]}})
    box, sphere, cyl = task.obstacles
    assert (box.kind, sphere.kind, cyl.kind) == ("box", "sphere", "cylinder")
    assert isinstance(box.coal(), coal.Box) and isinstance(sphere.coal(), coal.Sphere)
    assert isinstance(cyl.coal(), coal.Cylinder)
    # the box turned a quarter about z: its long side lies along y
    assert box.contains([0, 0.09, 0.5]) and not box.contains([0.09, 0, 0.5])
    assert np.allclose(box.aabb()[1] - box.aabb()[0], [0.1, 0.2, 0.1])
    assert cyl.contains([0.19, -0.5, 0]) and not cyl.contains([0, -0.5, 0.11])
    assert np.allclose(cyl.rotation[:, 2], [1, 0, 0]) and np.allclose(cyl.placement[:3, 3], [0, -0.5, 0])
    assert sphere.contains(np.array([[0, 0.59, 0], [0, 0.61, 0]])).tolist() == [True, False]
    # a target inside any of them is refused, naming the obstacle
    from modsyn.task import TaskError
    with pytest.raises(TaskError, match="inside obstacles.cylinders\\[0\\]"):
        Task.from_dict({"targets": [{"position": [0.15, -0.5, 0], "axis": [0, 0, 1]}],
                        "obstacles": {"cylinders": [{"center": [0, -0.5, 0], "radius": 0.1, "length": 0.4,
                                                     "axis": [1, 0, 0]}]}})
    again = Task.from_dict(task.to_dict())
    assert again.to_dict() == task.to_dict()


def test_fail_fast_gives_the_full_verdict_and_the_same_answer_on_every_target_it_tried(hebi11, reg, rng, fk_targets):
    """Targets of one arm (FK, some inside boxes' reach) evaluated on other arms: a fail-fast evaluation in any target
    order agrees with the full one on feasible-or-not, and on each target it attempted gives the same result; the
    targets after the first failing group are marked skipped and not reached."""
    full_stack, fast_stack = EvaluatorStack([reg.evaluator("casadi-ik")]), EvaluatorStack([reg.evaluator("casadi-ik")])
    source = Robot(random_arrangement(hebi11, rng, n_joints=5))
    boxes = (Box((0.5, 0.5, 0.3), (0.2, 0.2, 0.2)),)
    targets, _ = fk_targets(source, rng, 6, boxes)
    task = Task(tuple(targets), boxes=boxes)
    verdicts, skipped = [], 0
    arms = [source.arrangement] + [random_arrangement(hebi11, rng, n_joints=int(rng.integers(2, 7)))
                                   for _ in range(11)]
    for a in arms:
        full = full_stack.evaluate(a, task)
        order = [int(i) for i in rng.permutation(len(targets))]
        fast = fast_stack.evaluate(a, task, fail_fast=order)
        assert fast.feasible == full.feasible
        verdicts.append(full.feasible)
        tried = [i for i, t in enumerate(fast.targets) if t.failure != "skipped"]
        assert order[0] in tried
        for i in tried:
            assert fast.targets[i].reached == full.targets[i].reached
            np.testing.assert_array_equal(fast.targets[i].joint_angles, full.targets[i].joint_angles)
        for i in set(range(len(targets))) - set(tried):
            assert not fast.targets[i].reached
            skipped += 1
        if not full.feasible:  # stopped at the first group (1, 2, 4, ... in order) holding a failure
            first_fail = min(order.index(i) for i, t in enumerate(full.targets) if not t.reached)
            group_end = next(2 ** k - 1 for k in range(1, 8) if 2 ** k - 1 > first_fail)
            assert sorted(tried) == sorted(order[:min(group_end, len(order))])
    assert True in verdicts and False in verdicts and skipped > 0  # both verdicts and some skipping were exercised


def test_a_compiled_function_is_found_by_its_sources_without_being_built(tmp_path, monkeypatch):
    """A function given by its builder is looked up on disk by the text of the files that build it: a process
    that finds it does not build it again; an edited file builds it anew."""
    import shutil
    import casadi as ca
    from modsyn import casadi_chain as cc
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler: functions stay interpreted")
    monkeypatch.setenv("MODSYN_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("MODSYN_NO_JIT", raising=False)
    monkeypatch.setattr(cc, "_cache", {})
    source = tmp_path / "builder.py"
    source.write_text("# version 1\n")
    built = []

    def build():
        built.append(1)
        x = ca.SX.sym("x")
        return ca.Function("twice_x", [x], [2 * x])

    assert float(cc.compiled(build, name="twice_x", sources=(source,))(3)) == 6.0 and len(built) == 1
    cc._cache.clear()  # as a new process
    assert float(cc.compiled(lambda: pytest.fail("built again"), name="twice_x", sources=(source,))(4)) == 8.0
    source.write_text("# version 2\n")
    cc._cache.clear()
    assert float(cc.compiled(build, name="twice_x", sources=(source,))(5)) == 10.0 and len(built) == 2


def test_a_second_round_of_restarts_reaches_what_the_first_missed_and_loses_nothing(hebi11, reg, rng, fk_targets,
                                                                                    urdf_check):
    """FK-made targets (reachable by construction) that the task's 16 restarts miss: the second round (fresh
    restarts, `retry_restarts`) reaches some of them, every claim true by the exported URDF's pinocchio model; a
    target the first round reached keeps that answer."""
    first_only = EvaluatorStack([reg.evaluator("casadi-ik", retry_restarts=0)])
    both = EvaluatorStack([reg.evaluator("casadi-ik")])
    missed = gained = 0
    for _ in range(30):
        robot = Robot(random_arrangement(hebi11, rng, n_joints=int(rng.integers(4, 8))))
        targets, _ = fk_targets(robot, rng, 10, ())
        task = Task(tuple(targets))
        one, two = first_only.evaluate(robot, task), both.evaluate(robot, task)
        verify(urdf_check(robot), task, two)
        for r1, r2 in zip(one.targets, two.targets):
            if r1.reached:
                assert r2.reached and np.array_equal(r1.joint_angles, r2.joint_angles)
            else:
                missed += 1
                gained += r2.reached
    print(f"\nsecond round: {gained} of the {missed} FK-made targets the first round missed")
    assert missed > 0 and gained > 0


def test_the_second_round_goes_only_to_robots_that_missed_few_targets(hebi11, reg, rng, fk_targets):
    """`retry_missing=m`: a robot whose first round missed at most m targets gets the second round as without the
    option (the same answers), one that missed more gets the first round's answers; in a verdict (fail-fast) too."""
    first_only = EvaluatorStack([reg.evaluator("casadi-ik", retry_restarts=0)])
    both = EvaluatorStack([reg.evaluator("casadi-ik")])
    seen = set()
    for _ in range(40):
        robot = Robot(random_arrangement(hebi11, rng, n_joints=int(rng.integers(4, 8))))
        targets, _ = fk_targets(robot, rng, 10, ())
        task = Task(tuple(targets))
        one, two = first_only.evaluate(robot, task), both.evaluate(robot, task)
        misses = sum(not r.reached for r in one.targets)
        for m in (0, 1, 2):
            limited = EvaluatorStack([reg.evaluator("casadi-ik", retry_missing=m)]).evaluate(robot, task)
            expected = two if misses <= m else one
            for r, e in zip(limited.targets, expected.targets):
                assert r.reached == e.reached and np.array_equal(r.joint_angles, e.joint_angles)
            seen.add(misses <= m)
            verdict = EvaluatorStack([reg.evaluator("casadi-ik", retry_missing=m)]).evaluate(
                robot, task, fail_fast=list(range(len(targets))))
            if misses <= m:  # a robot the full evaluation's second round makes feasible gets it in the verdict too
                assert verdict.feasible == two.feasible
            else:
                assert not verdict.feasible
    assert seen == {True, False}  # both kinds of robot were met


def test_a_casadi_function_called_on_numpy_buffers_gives_its_own_outputs_bit_for_bit():
    """`casadi_chain.call` (a FunctionBuffer over the arrays' memory) against calling the function on DMs: the
    batched LM solver, and a function of two inputs and two outputs, one a matrix; a wrong size is refused."""
    import casadi as ca

    from modsyn import casadi_chain as cc
    rng = np.random.default_rng(3)
    solver = cc.batched_solver(4, 1, True, 3, 7)
    X = rng.random(solver.size_in(0))
    want = np.asarray(solver(X))
    assert want.shape == X.shape and not np.array_equal(want, X)
    got, = cc.call(solver, X[:, :])
    assert np.array_equal(got, want)
    a, b = ca.SX.sym("a", 3, 2), ca.SX.sym("b", 2)
    f = ca.Function("f", [a, b], [a @ b, ca.sin(a) * b[0]])
    A, B = rng.random((3, 2)), rng.random(2)
    out = cc.call(f, A, B)
    assert [o.shape for o in out] == [(3, 1), (3, 2)]
    for o, w in zip(out, f(A, B)):
        assert np.array_equal(o, np.asarray(w))
    with pytest.raises(ValueError, match="input 1 has 3 numbers, the function takes 2"):
        cc.call(f, A, np.zeros(3))
    sparse = ca.Function("sparse", [b], [ca.diag(b)])
    with pytest.raises(ValueError, match="sparse: call takes functions of dense inputs and outputs only"):
        cc.call(sparse, B)
