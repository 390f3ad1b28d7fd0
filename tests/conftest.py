"""Shared fixtures of the core acceptance tests.

The independent truth the tests compare against: numbers typed from `reference/hebi-x-series.md`, and pinocchio /
coal models loaded from the URDF that a Robot exports (the URDF is parsed by pinocchio's own parser, so the check does
not go through modsyn's model building).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from modsyn.registry import registry
from modsyn.robot import Robot
from modsyn.task import Target

# -- facts typed from reference/hebi-x-series.md (never read from the code under test) --------------------------------
X5_HEIGHT = 0.03105   # actuator output +z
X8_HEIGHT = 0.0451
LINK_D = 0.02         # X5 link cap offset
TOOL_TIP = 0.05       # DESIGN.md: tool tip 0.05 m along its z axis
G = 9.81


def link_mass(e: float) -> float:
    return 0.4 * e + 0.199


# mass of every built-in module, by name (DESIGN.md names, reference masses)
MASS = {
    "base-up": 0.0, "base-side": 0.0, "base-down": 0.0,
    "X5-9": 0.360, "X8-16": 0.500,
    "link-0.125": link_mass(0.125), "link-0.125-twist": link_mass(0.125),
    "link-0.25": link_mass(0.25), "link-0.25-twist": link_mass(0.25),
    "link-0.375": link_mass(0.375), "link-0.375-twist": link_mass(0.375),
    "link-0.50": link_mass(0.50), "link-0.50-twist": link_mass(0.50),
    "bracket-light-right": 0.100, "bracket-heavy-right-outside": 0.215,
    "tool": 0.1,
}


def _link_offset(e: float, t: float) -> float:
    return math.sqrt(e ** 2 + (LINK_D * math.sin(t)) ** 2 + (LINK_D * (1 + math.cos(t))) ** 2)


# length of each module's input->output translation, from the reference's frame rules
OFFSET = {
    "base-up": 0.0, "base-side": 0.0, "base-down": 0.0,
    "X5-9": X5_HEIGHT, "X8-16": X8_HEIGHT,
    **{f"link-{s}": _link_offset(float(s), 0.0) for s in ("0.125", "0.25", "0.375", "0.50")},
    **{f"link-{s}-twist": _link_offset(float(s), math.pi / 2) for s in ("0.125", "0.25", "0.375", "0.50")},
    "bracket-light-right": math.hypot(0.043, 0.040),
    "bracket-heavy-right-outside": math.hypot(0.0375, 0.055),
    "tool": TOOL_TIP,
}


def hand_length(arrangement) -> float:
    """Upper bound on base-to-tip distance: the sum of the modules' output offsets (triangle inequality)."""
    return sum(OFFSET[n] for n in arrangement.names)


# -- fixtures ---------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def reg():
    return registry()


@pytest.fixture(scope="session")
def hebi11(reg):
    return reg.module_set("hebi-11")


@pytest.fixture(scope="session")
def hebi16(reg):
    return reg.module_set("hebi-16-torque")


@pytest.fixture
def rng():
    return np.random.default_rng(20261207)


@pytest.fixture
def ik_stack(reg):
    from modsyn.evaluation import EvaluatorStack
    return EvaluatorStack([reg.evaluator("casadi-ik")])


def fk_targets(robot: Robot, rng: np.random.Generator, n: int, obstacles=(), max_tries: int = 20000):
    """`n` targets made by FK of random joint angles within limits whose configuration is free of self- and obstacle
    collision (robot's own exact checker) and whose tip lies outside every obstacle. Returns (targets, angles)."""
    checker = robot.collision_checker(obstacles)
    lo, hi = robot.chain.lower, robot.chain.upper
    targets, angles = [], []
    for _ in range(max_tries):
        q = rng.uniform(lo, hi)
        if checker.collides(q):
            continue
        T = robot.fk(q)
        if any(np.all(np.abs(T[:3, 3] - b.center) <= b.size / 2 + 1e-3) for b in obstacles):
            continue
        targets.append(Target(T[:3, 3].copy(), T[:3, 2].copy()))
        angles.append(q)
        if len(targets) == n:
            return targets, angles
    raise RuntimeError(f"could not sample {n} collision-free configurations of {robot}")


@pytest.fixture(name="fk_targets")
def fk_targets_fixture():
    return fk_targets


class UrdfCheck:
    """Independent verifier built only from an exported URDF file and obstacle boxes.

    Self-collision pairs: shapes of modules that are not the same or adjacent (adjacent modules touch at their shared
    interface by construction); the module of a shape is read from its URDF link name `m<k>_<module>`.
    """

    def __init__(self, urdf_path: Path, obstacles=()):
        self.path = Path(urdf_path)
        self.model = pin.buildModelFromUrdf(str(self.path))
        self.data = self.model.createData()
        self.geom = pin.buildGeomFromUrdf(self.model, str(self.path), pin.COLLISION)
        self.geom_data = pin.GeometryData(self.geom)
        self.tip = self.model.getFrameId("tip")
        self.module_of = []
        for o in self.geom.geometryObjects:
            link = self.model.frames[o.parentFrame].name
            m = re.match(r"m(\d+)_", link)
            assert m, f"URDF link {link!r} does not name its module position"
            self.module_of.append(int(m.group(1)))
        self.obstacles = []
        for b in obstacles:
            tf = coal.Transform3s()
            tf.setTranslation(np.asarray(b.center, dtype=float))
            self.obstacles.append((coal.Box(*np.asarray(b.size, dtype=float)), tf))

    def tip_pose(self, q) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.tip].homogeneous.copy()

    def errors(self, q, target) -> tuple[float, float]:
        T = self.tip_pose(q)
        p, n = np.asarray(target.position), np.asarray(target.axis)
        return float(np.linalg.norm(T[:3, 3] - p)), float(1.0 - T[:3, 2] @ n)

    def within_limits(self, q, tol=1e-9) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.model.lowerPositionLimit - tol) and np.all(q <= self.model.upperPositionLimit + tol))

    def _placements(self, q):
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data)
        out = []
        for M in self.geom_data.oMg:
            tf = coal.Transform3s()
            tf.setRotation(np.array(M.rotation))
            tf.setTranslation(np.array(M.translation))
            out.append(tf)
        return out

    def collisions(self, q) -> list[tuple[str, str, float]]:
        """Every colliding pair (self, non-adjacent modules, and robot vs obstacle) with its signed distance."""
        tfs = self._placements(q)
        objs = self.geom.geometryObjects
        found = []

        def test(s1, t1, s2, t2, n1, n2):
            req, res = coal.CollisionRequest(), coal.CollisionResult()
            if coal.collide(s1, t1, s2, t2, req, res) > 0:
                dres = coal.DistanceResult()
                coal.distance(s1, t1, s2, t2, coal.DistanceRequest(), dres)
                found.append((n1, n2, float(dres.min_distance)))

        for a in range(len(objs)):
            for b in range(a + 1, len(objs)):
                if abs(self.module_of[a] - self.module_of[b]) > 1:
                    test(objs[a].geometry, tfs[a], objs[b].geometry, tfs[b], objs[a].name, objs[b].name)
            for k, (box, tf) in enumerate(self.obstacles):
                test(objs[a].geometry, tfs[a], box, tf, objs[a].name, f"obstacle {k}")
        return found

    def gravity(self, q) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)).copy()


def verify(check, task, evaluation, extra_failures=()):
    """Independent truth for every claim of an evaluation; returns the number of reached targets."""
    assert len(evaluation.targets) == len(task.targets)
    n = 0
    for target, r in zip(task.targets, evaluation.targets):
        q = np.asarray(r.joint_angles)
        assert q.shape == (check.model.nq,)
        ep, ea = check.errors(q, target)
        assert r.position_error == pytest.approx(ep, abs=1e-9)
        assert r.axis_error == pytest.approx(ea, abs=1e-9)
        if r.reached:
            n += 1
            assert ep <= task.eps_p and ea <= task.eps_n
            assert check.within_limits(q)
            assert check.collisions(q) == []
            assert r.penetration == 0.0 and r.failure == ""
        else:
            assert r.failure in ("unreachable", "collision", *extra_failures)
            if r.failure == "collision":  # a pose solution was found, and it does collide
                assert ep <= task.eps_p and ea <= task.eps_n
                assert check.collisions(q) != []
                assert r.penetration >= 0.0
    return n


@pytest.fixture
def urdf_check(tmp_path):
    """`urdf_check(robot, obstacles=())`: export the robot's URDF to tmp_path and build an UrdfCheck from the file."""
    count = [0]

    def make(robot: Robot, obstacles=()) -> UrdfCheck:
        count[0] += 1
        path = tmp_path / f"robot{count[0]}.urdf"
        path.write_text(robot.urdf())
        return UrdfCheck(path, obstacles)
    return make
