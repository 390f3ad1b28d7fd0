"""The tool check (`modsyn.tool_check`): a proof that an end-effector cannot reach a target, held against poses sampled
within the task's tolerances, a real robot's collision checker at configurations that reach the target, the
evaluator's verdict, and the searches that use it."""
from __future__ import annotations

import math
from pathlib import Path

import coal
import numpy as np
import pytest

from modsyn.arrangement import Arrangement
from modsyn.bounds import Pruner
from modsyn.module import Module, Origin, Shape
from modsyn.moduleset import ModuleSet
from modsyn.registry import registry
from modsyn.robot import Robot, coal_shape, coal_transform
from modsyn.rotations import rotation_about
from modsyn.search import Budget, search
from modsyn.task import Box, Target, Task, random_task
from modsyn.tool_check import Allowance, _invariant, blocking

import small_tasks as st
from modsyn_plugins.exhaustive import Exhaustive

HANDMADE = str(Path(__file__).resolve().parents[1] / "bench" / "catalogues" / "handmade-6dof.json")


def tool_collides(tool, T_tip, task) -> bool:
    """Whether the end-effector's shapes, its tip at T_tip, touch an obstacle (coal, as the collision checker)."""
    to_input = T_tip @ np.linalg.inv(tool.transform.matrix)
    for s in tool.shapes:
        tf = coal_transform(to_input @ s.origin.matrix)
        for o in task.obstacles:
            if coal.collide(coal_shape(s), tf, o.coal(), coal_transform(o.placement), coal.CollisionRequest(),
                            coal.CollisionResult()):
                return True
    return False


def admissible_poses(target, task, rng, n):
    """Tip poses the reach rule accepts for `target`, a third of them on the tolerances' edges."""
    theta = math.acos(1.0 - task.eps_n)
    out = []
    for k in range(n):
        edge = k % 3 == 0
        u = rng.normal(size=3)
        u *= (task.eps_p if edge else task.eps_p * rng.uniform() ** (1 / 3)) / np.linalg.norm(u)
        if target.full_pose:
            w = rng.normal(size=3)
            w *= (task.eps_r if edge else task.eps_r * rng.uniform()) / np.linalg.norm(w)
            R = rodrigues(w) @ target.orientation
        else:
            R0 = rotation_about(target.axis)
            phi = theta if edge else theta * math.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * math.pi)
            tilt = R0 @ np.array([math.cos(a), math.sin(a), 0.0]) * phi
            s = rng.uniform(0, 2 * math.pi)
            spin = np.array([[math.cos(s), -math.sin(s), 0], [math.sin(s), math.cos(s), 0], [0, 0, 1]])
            R = rodrigues(tilt) @ R0 @ spin
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, target.position + u
        # the sample really is admissible, by the task's own rule (with a hair of slack for the edge)
        e_p, e_n, e_r = task.errors(target, T)
        assert e_p <= task.eps_p * (1 + 1e-9) and (e_r <= task.eps_r * (1 + 1e-9) if target.full_pose
                                                   else e_n <= task.eps_n * (1 + 1e-9) + 1e-12)
        out.append(T)
    return out


def rodrigues(w):
    """Rodrigues' formula, written here so that the sampler does not share the proof's exponential map."""
    w = np.asarray(w, dtype=float)
    a = np.linalg.norm(w)
    if a < 1e-15:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def hebi_tool():
    return registry().module_set("hebi-11")["tool"]


def ball_tool():
    """A made-up end-effector of a sphere and a capsule, both off the tool axis."""
    d = hebi_tool().to_dict()
    d["name"] = "ball"
    d["shapes"] = [{"type": "sphere", "radius": 0.02, "origin": {"xyz": [0.01, 0.0, 0.03]}},
                   {"type": "capsule", "radius": 0.01, "length": 0.03, "origin": {"xyz": [0.0, 0.01, 0.01],
                                                                                 "rpy": [0.3, 0.0, 0.0]}}]
    return Module.from_dict(d)


def box_tool():
    """A made-up end-effector that is not a solid of revolution about its axis (a flat blade off the axis), so the
    proof has to cover its spin."""
    d = hebi_tool().to_dict()
    d["name"] = "blade"
    d["shapes"] = [{"type": "box", "size": [0.08, 0.01, 0.04], "origin": {"xyz": [0.03, 0.0, 0.03], "rpy": [0, 0, 0]}}]
    return Module.from_dict(d)


def cube_on_the_tool(side: float):
    """hebi-11's tool, a target, and a cube of `side` centred on the tool's shape at the target's own pose."""
    target = Target(np.array([0.5, 0.1, 0.3]), np.array([0.3, -0.2, 1.0]))
    centre = target.position - 0.025 * target.axis
    return hebi_tool(), target, Task((target,), boxes=(Box(tuple(centre), (side, side, side)),))


# -- the proof against sampled poses ------------------------------------------------------------------------------
def test_a_tool_buried_in_a_box_is_proven_blocked_and_every_sampled_pose_collides():
    tool, target, task = cube_on_the_tool(0.06)  # deeper than the tolerances can move the tool
    proof = blocking(tool, target, task)
    assert proof is not None and proof.obstacles == (0,)
    assert "target 0" in proof.message() and "obstacle 0 (box" in proof.message()
    rng = np.random.default_rng(1)
    assert all(tool_collides(tool, T, task) for T in admissible_poses(target, task, rng, 1500))


def test_a_tool_that_can_dodge_within_the_tolerances_is_not_proven_blocked():
    tool = hebi_tool()  # a cylinder of radius 1.5 cm, 0.2-4.8 cm behind the tip
    target = Target(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    # a wall whose face is 1.2 cm from the tool axis: the target's own pose overlaps it by 3 mm
    task = Task((target,), boxes=(Box((0.062, 0.0, 0.0), (0.1, 0.3, 0.3)),))
    T = np.eye(4)
    assert tool_collides(tool, T, task)
    T[0, 3] = -0.005  # half the position tolerance away from the wall: free
    assert task.reached(target, T) and not tool_collides(tool, T, task)
    assert blocking(tool, target, task) is None


def test_a_proof_out_of_budget_is_no_proof():
    # a 1.5 cm cube on the tool's axis: blocked (the tolerances move that point by at most 1.35 cm), in a few cells
    tool, target, task = cube_on_the_tool(0.015)
    proof = blocking(tool, target, task)
    assert proof is not None and proof.cells > 1
    assert blocking(tool, target, task, max_cells=proof.cells - 1) is None
    # and out of distance queries: the allowance, shared by a caller's proofs, is spent and no more
    allowance = Allowance(10)
    assert blocking(tool, target, task, allowance=allowance) is None and allowance.left == -1


@pytest.mark.parametrize("full_pose", [False, True])
def test_every_proof_on_protocol_tasks_holds_for_sampled_poses(full_pose):
    """Soundness on the benchmark's own task stream (seed 7), for four tools (a cylinder, a blade and a ball with a
    capsule, the last two not symmetric about the tool axis), with axis targets and with the same targets as full
    poses."""
    tools = [registry().module_set(HANDMADE)["gripper"], hebi_tool(), box_tool(), ball_tool()]
    rng = np.random.default_rng(7)
    sample_rng = np.random.default_rng(0)
    proofs = refuted_near = 0
    for _ in range(50):
        task = random_task(rng)
        if full_pose:
            poses = [Target(t.position, None, rotation_about(t.axis)) for t in task.targets]
            task = task.with_targets(tuple(poses))
        for tool in tools:
            for i, t in enumerate(task.targets):
                proof = blocking(tool, t, task, i)
                samples = admissible_poses(t, task, sample_rng, 200 if proof else 20)
                hits = [tool_collides(tool, T, task) for T in samples]
                if proof is not None:
                    proofs += 1
                    assert all(hits), (tool.name, i)
                elif any(hits):
                    refuted_near += 1
    # the check proves something on this stream (handmade-6dof's gripper: sets 22 and 43), and declines targets
    # where some sampled pose collides but not every one
    assert proofs >= 2 and refuted_near >= 5


# -- a real robot at the target -----------------------------------------------------------------------------------
def _buried_target_task():
    """A hebi-11 robot at a collision-free configuration, its tip's pose the target, and a box around its tool (the
    box is axis-aligned and the tool is not, so the tip lies outside it)."""
    ms = registry().module_set("hebi-11")
    arrangement = Arrangement.parse(ms, "base-up > X5-9 > link-0.50-twist > X5-9 > bracket-light-right > X5-9 > tool")
    robot = Robot(arrangement)
    rng = np.random.default_rng(3)
    q = rng.uniform(robot.chain.lower, robot.chain.upper)
    while robot.collision_checker(()).collides(q):
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
    T = robot.fk(q)
    target = Target(T[:3, 3].copy(), T[:3, 2].copy())
    # 1-6 cm behind the tip along its axis (a task file may not put the target itself inside an obstacle)
    centre = target.position - 0.035 * target.axis
    task = Task((target,), boxes=(Box(tuple(centre), (0.05, 0.05, 0.05)),), name="buried", module_set="hebi-11")
    return ms, arrangement, robot, q, task


def test_every_configuration_of_a_real_robot_that_reaches_a_proven_target_collides():
    ms, arrangement, robot, q, task = _buried_target_task()
    assert Pruner(task, ms).reason(arrangement) == "tool"
    checker = robot.collision_checker(task.obstacles)
    rng = np.random.default_rng(5)
    reaching = 0
    for _ in range(3000):
        q2 = q + rng.normal(scale=0.01, size=len(q))
        if task.reached(task.targets[0], robot.fk(q2)):
            reaching += 1
            assert checker.collides(q2)
    assert reaching >= 50


def test_a_search_on_a_task_no_robot_can_do_stops_before_any_evaluation(tmp_path):
    from click.testing import CliRunner
    from modsyn.cli import main
    ms, _, _, _, task = _buried_target_task()
    result = search(task, ms, Exhaustive(stop_at_first=True, order="bound"), st.stack_for(("casadi-ik",)), None,
                    Budget(seconds=30))
    assert result.evaluations == 0 and not result.feasible and result.lower_bound == math.inf
    summary = result.summary()
    assert summary["proven_infeasible"] and summary["stopped_by"] == "exhausted"
    assert "target 0: the end-effector 'tool' overlaps obstacle 0" in summary["stats"]["unreachable"][0]
    path = tmp_path / "buried.json"
    task.save(path)
    out = CliRunner().invoke(main, ["search", str(path), "--time-limit", "10", "--out", str(tmp_path / "out")])
    assert out.exit_code != 0
    assert "no robot of hebi-11 can do this task" in out.output and "target 0" in out.output
    assert not (tmp_path / "out" / "result.json").exists()


# -- the module that holds the tool --------------------------------------------------------------------------------
def _inside(shape, P, x) -> bool:
    """Whether point x (the shape's parent frame) lies in `shape` at pose P: the primitives' own definitions."""
    y = np.linalg.inv(P) @ np.append(x, 1.0)
    d = shape.dims
    if shape.type == "box":
        return bool(np.all(np.abs(y[:3]) <= np.asarray(d) / 2 + 1e-12))
    if shape.type == "sphere":
        return bool(np.linalg.norm(y[:3]) <= d[0] + 1e-12)
    if shape.type == "cylinder":
        return bool(math.hypot(y[0], y[1]) <= d[0] + 1e-12 and abs(y[2]) <= d[1] / 2 + 1e-12)
    z = min(max(y[2], -d[1] / 2), d[1] / 2)  # capsule: within its radius of its segment
    return bool(np.linalg.norm(y[:3] - [0.0, 0.0, z]) <= d[0] + 1e-12)


def _rot_z(q):
    T = np.eye(4)
    T[:2, :2] = [[math.cos(q), -math.sin(q)], [math.sin(q), math.cos(q)]]
    return T


@pytest.mark.parametrize("shape, xyz, rpy", [
    (Shape("box", (0.106, 0.072, 0.027)), (-0.0142, -0.0031, -0.0155), (0.0, 0.0, 0.4)),  # hebi-11's X5-9, turned
    (Shape("box", (0.1, 0.1, 0.05)), (0.01, 0.0, -0.03), (0.02, -0.01, 0.0)),  # tilted by 1.3 degrees
    (Shape("cylinder", (0.04, 0.06)), (0.0, 0.015, -0.03), (math.pi, 0.0, 0.0)),
    (Shape("capsule", (0.03, 0.05)), (0.005, 0.005, -0.04), (0.0, 0.0, 0.0)),
    (Shape("sphere", (0.05,)), (0.02, -0.01, -0.05), (0.0, 0.0, 0.0)),
])
def test_an_actuator_body_holds_its_invariant_part_at_every_joint_angle(shape, xyz, rpy):
    """The part `_invariant` keeps of a shape in an actuator's output frame is a solid of revolution about the joint
    axis, and every point of it lies in the shape turned by any joint angle (points sampled in it and on its surface,
    angles at random)."""
    P = Origin(xyz, rpy).matrix
    part, Q = _invariant(shape, P)
    assert np.allclose(Q[:3, :3], np.eye(3)) and np.allclose(Q[:2, 3], 0.0)
    rng = np.random.default_rng(2)
    r, half = part.dims[0], (part.dims[1] / 2 if part.type != "sphere" else 0.0)
    for _ in range(2000):
        if part.type == "sphere":
            v = rng.normal(size=3)
            x = v / np.linalg.norm(v) * r * rng.uniform() ** (1 / 3)
        else:
            a, rho = rng.uniform(0, 2 * math.pi), r * math.sqrt(rng.uniform(0.6, 1.0))  # mostly near the rim
            z = rng.uniform(-half, half)
            if part.type == "capsule":  # and the end caps
                z += np.sign(z) * rng.uniform() * math.sqrt(max(r * r - rho * rho, 0.0))
            x = np.array([rho * math.cos(a), rho * math.sin(a), z])
        x = x + Q[:3, 3]
        q = rng.uniform(-math.pi, math.pi)
        assert _inside(shape, _rot_z(q) @ P, x)
    # a shape across the axis keeps nothing: its turns share no volume
    assert _invariant(Shape("box", (0.02, 0.02, 0.02)), Origin((0.05, 0.0, 0.0)).matrix) is None
    assert _invariant(Shape("cylinder", (0.02, 0.1)), Origin((0.0, 0.0, 0.0), (math.pi / 2, 0, 0)).matrix) is None


def _held_target_task():
    """A hebi-11 robot at a collision-free configuration, its tip's pose the target, and a plate across the tool axis
    around the body of the actuator that holds the tool (X5-9: its housing 0-2.7 cm behind the tool's input), clear
    of the tool at the target's own pose."""
    ms, arrangement, robot, q, task = _buried_target_task()
    target = task.targets[0]
    tool = ms["tool"]
    # the tool's input is 5 cm behind the tip; the plate spans 0.4-6 cm behind the input, 16 cm wide, turned with the
    # tip so that it is square to the axis
    T = robot.fk(q)
    centre = target.position - (0.05 + 0.032) * target.axis
    plate = Box(tuple(centre), (0.16, 0.16, 0.056), T[:3, :3])
    return ms, arrangement, robot, q, Task((target,), boxes=(plate,), name="held", module_set="hebi-11"), tool


def test_a_tool_whose_holder_cannot_fit_is_proven_blocked_on_it_and_every_sampled_pose_collides():
    ms, arrangement, robot, q, task, tool = _held_target_task()
    target = task.targets[0]
    holder = ms["X5-9"]
    assert blocking(tool, target, task) is None  # the tool alone fits: the target's own pose is clear
    assert not tool_collides(tool, robot.fk(q), task)
    proof = blocking(tool, target, task, holder=holder)
    assert proof is not None and proof.holder == "X5-9"
    assert "'tool' on 'X5-9'" in proof.message() and "whatever the joint angle" in proof.message()
    # the actuator's whole housing, turned by any joint angle, at admissible tip poses: it always touches the plate
    rng = np.random.default_rng(4)
    housing = holder.shapes[0]
    for T_tip in admissible_poses(target, task, rng, 1500):
        tool_input = T_tip @ np.linalg.inv(tool.transform.matrix)
        holder_input = tool_input @ _rot_z(-rng.uniform(-math.pi, math.pi)) @ np.linalg.inv(holder.transform.matrix)
        o = task.obstacles[0]
        assert coal.collide(coal_shape(housing), coal_transform(holder_input @ housing.origin.matrix), o.coal(),
                            coal_transform(o.placement), coal.CollisionRequest(), coal.CollisionResult())
    # and a real robot: every configuration near the target's that reaches it collides
    assert Pruner(task, ms).reason(arrangement) == "tool"
    checker = robot.collision_checker(task.obstacles)
    reaching = 0
    for _ in range(3000):
        q2 = q + rng.normal(scale=0.01, size=len(q))
        if task.reached(target, robot.fk(q2)):
            reaching += 1
            assert checker.collides(q2)
    assert reaching >= 50


def test_when_every_module_that_can_hold_the_tool_is_blocked_no_search_starts():
    """The plate leaves hebi-11's tool room, but none of the seven modules that can hold it: the task is proven
    infeasible before any evaluation, one proof per holder; a catalogue whose tool only an actuator may hold needs
    the one proof."""
    ms, arrangement, robot, q, task, tool = _held_target_task()
    holders = {ms.names[h] for h in np.flatnonzero(ms.follows[:, ms.index("tool")])}
    assert len(holders) == 7
    proofs = Pruner(task, ms).unreachable()
    assert proofs and {p.holder for p in proofs} == holders
    result = search(task, ms, Exhaustive(stop_at_first=True, order="bound"), st.stack_for(("casadi-ik",)), None,
                    Budget(seconds=30))
    assert result.evaluations == 0 and result.summary()["proven_infeasible"]
    assert "the end-effector 'tool' on 'X5-9'" in result.stats["unreachable"][0]
    d = tool.to_dict()
    d["inputs"] = ["actuator-output"]
    only = ModuleSet("hebi-11-actuator-held", [m if m.name != "tool" else Module.from_dict(d) for m in ms.modules],
                     n_max=ms.n_max)
    assert [p.holder for p in Pruner(task, only).unreachable()] == ["X5-9"]


def _holder_collides(holder, tool, T_tip, q, task) -> bool:
    """Whether the holder's shapes (its joint at angle q, if an actuator) or the tool's, the tip at T_tip, touch an
    obstacle."""
    tool_input = T_tip @ np.linalg.inv(tool.transform.matrix)
    turn = _rot_z(-q) if holder.joint is not None else np.eye(4)
    holder_input = tool_input @ turn @ np.linalg.inv(holder.transform.matrix)
    for s in holder.shapes:
        for o in task.obstacles:
            if coal.collide(coal_shape(s), coal_transform(holder_input @ s.origin.matrix), o.coal(),
                            coal_transform(o.placement),
                            coal.CollisionRequest(), coal.CollisionResult()):
                return True
    return tool_collides(tool, T_tip, task)


def test_every_held_proof_on_protocol_tasks_holds_for_sampled_poses():
    """Soundness on the benchmark's task stream (seed 7) for every (holder, end-effector) pair of handmade-6dof and
    hebi-11: where the pair is proven blocked, the holder's whole shapes at any joint angle, or the tool's, touch an
    obstacle at every sampled admissible pose."""
    rng, sample_rng = np.random.default_rng(7), np.random.default_rng(1)
    kits = [registry().module_set(HANDMADE), registry().module_set("hebi-11")]
    proofs = 0
    for _ in range(50):
        task = random_task(rng)
        for ms in kits:
            pruner = Pruner(task, ms)
            for j in np.flatnonzero(ms.is_end_effector):
                for h in np.flatnonzero(ms.follows[:, j]):
                    proof = pruner.held_blocked(int(h), int(j))
                    if proof is None or pruner.tool_blocked(int(j)) is not None:
                        continue
                    proofs += 1
                    holder, tool = ms.modules[h], ms.modules[j]
                    target = task.targets[proof.target]
                    for T in admissible_poses(target, task, sample_rng, 300):
                        assert _holder_collides(holder, tool, T, sample_rng.uniform(-math.pi, math.pi), task)
    assert proofs >= 2  # handmade-6dof's set 49: its gripper on either actuator, at target 4


# -- a catalogue with two tools: the blocked one is pruned, the other one used --------------------------------------
def test_a_blocked_tool_is_pruned_and_the_search_finds_the_robot_with_the_other():
    hebi = registry().module_set("hebi-11").subset(st.REDUCED_11, name="hebi-11-two-tools", n_max=8)
    d = hebi["tool"].to_dict()
    # a flange: a disc of radius 8 cm just behind the tip (hebi-11's tool is a rod of radius 1.5 cm)
    d["name"] = "flange-tool"
    d["shapes"] = [{"type": "cylinder", "radius": 0.08, "length": 0.01, "origin": {"xyz": [0.0, 0.0, 0.045]}}]
    ms = ModuleSet("hebi-11-two-tools", [*hebi.modules, Module.from_dict(d)], n_max=8)
    maker = Arrangement.parse(ms, "base-up > X5-9 > bracket-light-right > X5-9 > link-0.50-twist > X5-9 > tool")
    robot = Robot(maker)
    rng = np.random.default_rng(11)
    # a block beside the tip, 5-13 cm off its axis and 3 cm either side of the flange's plane, turned with the tip:
    # the flange reaches 3 cm into it, the rod ends 3.5 cm short of it
    for _ in range(2000):
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
        T = robot.fk(q)
        target = Target(T[:3, 3].copy(), T[:3, 2].copy())
        box = Box(tuple(T[:3, 3] + T[:3, :3] @ np.array([0.09, 0.0, -0.005])), (0.08, 0.08, 0.06), T[:3, :3])
        if not robot.collision_checker((box,)).collides(q) and not box.contains(target.position):
            break
    else:
        raise AssertionError("no configuration clear of the box")
    task = Task((target,), boxes=(box,), name="two-tools")
    pruner = Pruner(task, ms)
    flanged = Arrangement.parse(ms, "base-up > X5-9 > bracket-light-right > X5-9 > link-0.50-twist > X5-9 > "
                                    "flange-tool")
    assert pruner.reason(flanged) == "tool" and pruner.reason(maker) is None
    assert pruner.unreachable() is None
    # the evaluator, asked anyway, does not reach the target with the flange
    stack = st.stack_for(("casadi-ik",))
    assert not stack.evaluate(flanged, task).targets[0].reached
    seen = {}
    result = search(task, ms, Exhaustive(stop_at_first=True, order="bound"), stack, None, Budget(seconds=120),
                    on_progress=lambda ctx: seen.setdefault("ctx", ctx))
    assert result.feasible and result.best.arrangement.names[-1] == "tool"
    assert result.stats["pruned"]["tool"] > 0
    assert all(a.names[-1] != "flange-tool" for a in seen["ctx"].cache)


def test_the_benchmark_counts_a_set_proven_infeasible(tmp_path):
    from click.testing import CliRunner
    import csv
    from modsyn.cli import main
    _, _, _, _, task = _buried_target_task()
    (tmp_path / "tasks").mkdir()
    task.save(tmp_path / "tasks" / "set-000.json")
    out = CliRunner().invoke(main, ["bench", "--set", "hebi-11", "--sets", str(tmp_path / "tasks"), "--methods",
                                    "exhaustive,genetic", "--max-evaluations", "5", "--workers", "1",
                                    "--no-progress", "--out", str(tmp_path / "bench")])
    assert out.exit_code == 0, out.output
    with open(tmp_path / "bench" / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["method"] for r in rows} == {"exhaustive", "genetic"}
    assert all(r["proven_infeasible"] == "true" and r["evaluations"] == "0" for r in rows)
    table = (tmp_path / "bench" / "table.md").read_text()
    assert table.count("| 1/1 (1 proven infeasible) |") == 2
