"""Robot: an arrangement built for evaluation, as a pinocchio Model, a coal GeometryModel and a URDF, standing at a
base pose in the world (the task's `base`; the origin by default).

The Model and GeometryModel are descriptions; scratch `Data` lives with whoever computes (see `CollisionChecker`).
"""
from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path
from xml.sax.saxutils import escape

import coal
import numpy as np
import pinocchio as pin

from .arrangement import Arrangement
from .chain import Chain
from .files import atomic_write
from .mesh import load_mesh
from .module import matrix_rpy


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.array(T[:3, :3]), np.array(T[:3, 3]))


def coal_transform(T: np.ndarray) -> coal.Transform3s:
    """A 4x4 pose as coal's transform."""
    tf = coal.Transform3s()
    tf.setRotation(np.array(T[:3, :3]))
    tf.setTranslation(np.array(T[:3, 3]))
    return tf


def coal_shape(shape):
    t, d = shape.type, shape.dims
    if t == "box":
        return coal.Box(*d)
    if t == "sphere":
        return coal.Sphere(d[0])
    if t == "cylinder":
        return coal.Cylinder(d[0], d[1])
    if t == "capsule":
        return coal.Capsule(d[0], d[1])
    if t == "mesh":  # a BVH model, read once per process and shared (coal's queries do not modify it)
        return load_mesh(shape.file, shape.scale)
    raise ValueError(f"no coal shape for {t}")


def joint_name(j: int) -> str:
    """The name of joint j (from 0) in the pinocchio model and in the URDF, so that both name a joint alike."""
    return f"joint{j + 1}"


def _finite(x: float, fallback: float) -> float:
    return float(x) if math.isfinite(x) else fallback


class Robot:
    """Build once per arrangement; cheap to keep (the search caches nothing else per robot)."""

    TIP = "tip"

    def __init__(self, arrangement: Arrangement, base=None):
        if not arrangement.complete:
            raise ValueError(f"a robot needs a complete arrangement (ending with an end-effector): {arrangement}")
        self.arrangement = arrangement
        self.base = None if base is None else np.array(base, dtype=float)
        self.chain = Chain.of(arrangement, self.base)

    def __repr__(self):
        return f"Robot({self.arrangement})" if self.base is None else f"Robot({self.arrangement}, base at " \
            f"{self.base[:3, 3].tolist()})"

    def at(self, base) -> "Robot":
        """This robot standing at `base` (4x4 or None): itself when it already stands there, else a copy, kept."""
        same = (base is None and self.base is None) or (base is not None and self.base is not None
                                                        and np.array_equal(base, self.base))
        if same:
            return self
        placed = self.__dict__.setdefault("_placed", {})
        key = None if base is None else np.asarray(base, dtype=float).tobytes()
        if key not in placed:
            placed[key] = Robot(self.arrangement, base)
        return placed[key]

    def for_task(self, task) -> "Robot":
        """This robot at `task`'s base pose: what every evaluator checks."""
        return self.at(task.base)

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    @property
    def joint_names(self) -> list[str]:
        return [joint_name(j) for j in range(self.n_joints)]

    # -- pinocchio ------------------------------------------------------------------------------------------------
    @cached_property
    def model(self) -> pin.Model:
        return self.build_model()

    def build_model(self, payload: float = 0.0) -> pin.Model:
        """The pinocchio model; `payload` kg is added as a point mass at the tip."""
        c = self.chain
        model = pin.Model()
        model.name = "modsyn_robot"
        parent = 0
        for j, jm in enumerate(c.joints):
            parent = model.addJoint(parent, pin.JointModelRZ(), _se3(c.fixed[j]), joint_name(j),
                                    np.array([_finite(jm.peak_torque, 1e6)]), np.array([_finite(jm.max_velocity, 1e3)]),
                                    np.array([jm.lower]), np.array([jm.upper]))
        for pi_ in c.inertias:
            model.appendBodyToJoint(pi_.body, pin.Inertia(pi_.mass, pi_.com, pi_.inertia), pin.SE3.Identity())
        if payload > 0:
            model.appendBodyToJoint(c.n_joints, pin.Inertia(payload, c.fixed[-1][:3, 3].copy(), np.zeros((3, 3))),
                                    pin.SE3.Identity())
        for k, (body, T) in enumerate(c.module_frames):
            model.addFrame(pin.Frame(f"m{k}_{self.arrangement.names[k]}", body, _se3(T), pin.FrameType.OP_FRAME))
        model.addFrame(pin.Frame(self.TIP, c.n_joints, _se3(c.fixed[-1]), pin.FrameType.OP_FRAME))
        return model

    @cached_property
    def tip_frame(self) -> int:
        return self.model.getFrameId(self.TIP)

    def fk(self, q, data: pin.Data | None = None) -> np.ndarray:
        """Tip pose (4x4) by pinocchio."""
        data = data or self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMf[self.tip_frame].homogeneous

    def gravity_torques(self, q, payload: float = 0.0, data: pin.Data | None = None) -> np.ndarray:
        """Static joint torques holding the arm against gravity (-z, 9.81 m/s^2): RNEA at zero velocity. `data`: a
        Data of `gravity_model(payload)` kept by a caller that asks for many poses (making one costs more than the
        RNEA)."""
        model = self.gravity_model(payload)
        return pin.computeGeneralizedGravity(model, data or model.createData(), np.asarray(q, dtype=float)).copy()

    def gravity_model(self, payload: float = 0.0) -> pin.Model:
        """The model whose gravity torques `gravity_torques` computes: the arm's, with `payload` kg at the tip."""
        return self.model if payload == 0 else self._payload_model(payload)

    def _payload_model(self, payload: float) -> pin.Model:
        cache = self.__dict__.setdefault("_payload_models", {})
        if payload not in cache:
            cache[payload] = self.build_model(payload)
        return cache[payload]

    # -- collision geometry ---------------------------------------------------------------------------------------
    def geometry_objects(self) -> list[pin.GeometryObject]:
        objs = []
        for i, ps in enumerate(self.chain.shapes):
            name = f"m{ps.module}_{self.arrangement.names[ps.module]}_{i}"
            objs.append(pin.GeometryObject(name, ps.body, _se3(ps.pose), coal_shape(ps.shape)))
        return objs

    @cached_property
    def self_collision_pairs(self) -> list[tuple[int, int]]:
        """Shape pairs checked for self-collision: all but those of one module or of adjacent modules, which touch
        by construction at their shared interface."""
        mods = [ps.module for ps in self.chain.shapes]
        return [(a, b) for a in range(len(mods)) for b in range(a + 1, len(mods)) if abs(mods[a] - mods[b]) > 1]

    @cached_property
    def geometry_model(self) -> pin.GeometryModel:
        gm = pin.GeometryModel()
        for o in self.geometry_objects():
            gm.addGeometryObject(o)
        for a, b in self.self_collision_pairs:
            gm.addCollisionPair(pin.CollisionPair(a, b))
        return gm

    def collision_checker(self, obstacles=()) -> "CollisionChecker":
        return CollisionChecker(self, tuple(obstacles))

    def collision_checker_for(self, task) -> "CollisionChecker":
        """The checker of this robot, at `task`'s base, in `task`'s obstacles, kept for the evaluators that follow
        each other."""
        placed = self.for_task(task)
        if placed is not self:
            return placed.collision_checker_for(task)
        cached = self.__dict__.get("_checker")
        if cached is None or cached[0] is not task:
            cached = (task, self.collision_checker(task.obstacles))
            self.__dict__["_checker"] = cached
        return cached[1]

    # -- URDF -----------------------------------------------------------------------------------------------------
    def urdf(self, name: str = "modsyn_robot") -> str:
        """One URDF link per module, fixed joints between rigidly joined modules, a revolute joint at each actuator
        output, and a `tip` link at the end-effector output."""
        arr = self.arrangement

        def origin(T):
            r = matrix_rpy(T[:3, :3])
            return (f'<origin xyz="{T[0, 3]:.17g} {T[1, 3]:.17g} {T[2, 3]:.17g}" '
                    f'rpy="{r[0]:.17g} {r[1]:.17g} {r[2]:.17g}"/>')

        def geometry(s):
            t, d = s.type, s.dims
            if t == "box":
                return f'<box size="{d[0]:.17g} {d[1]:.17g} {d[2]:.17g}"/>'
            if t == "sphere":
                return f'<sphere radius="{d[0]:.17g}"/>'
            if t == "mesh":  # the absolute path: the URDF is read from wherever it was written to
                sc, f = s.scale, escape(s.file, {'"': "&quot;"})
                return f'<mesh filename="{f}" scale="{sc[0]:.17g} {sc[1]:.17g} {sc[2]:.17g}"/>'
            return f'<{t} radius="{d[0]:.17g}" length="{d[1]:.17g}"/>'

        out = [f'<?xml version="1.0"?>', f'<robot name="{escape(name)}">',
               f'  <!-- modsyn arrangement ({arr.module_set.name}): {escape(str(arr))} -->', '  <link name="base_link"/>']
        if self.base is not None:  # the task's base pose: the whole arm hangs from it
            out += ['  <link name="world"/>', f'  <joint name="base_placement" type="fixed"><parent link="world"/>'
                    f'<child link="base_link"/>{origin(self.base)}</joint>']
        link_names = [f"m{k}_{n}" for k, n in enumerate(arr.names)]
        parent, parent_T, joint_no = "base_link", np.eye(4), 0
        for k, m in enumerate(arr.modules):
            lk = link_names[k]
            out.append(f'  <link name="{escape(lk)}">')
            if m.mass > 0:
                ixx, iyy, izz, ixy, ixz, iyz = m.inertia
                out.append(f'    <inertial>{origin(np.block([[np.eye(3), np.array(m.com)[:, None]], [np.zeros((1, 3)), 1]]))}'
                           f'<mass value="{m.mass:.17g}"/><inertia ixx="{ixx:.17g}" ixy="{ixy:.17g}" '
                           f'ixz="{ixz:.17g}" iyy="{iyy:.17g}" iyz="{iyz:.17g}" izz="{izz:.17g}"/></inertial>')
            for s in m.shapes:
                out.append(f'    <collision>{origin(s.origin.matrix)}<geometry>{geometry(s)}</geometry></collision>')
                if s.type == "mesh":  # viewers draw the visual geometry only
                    out.append(f'    <visual>{origin(s.origin.matrix)}<geometry>{geometry(s)}</geometry></visual>')
            out.append('  </link>')
            prev = arr.modules[k - 1] if k else None
            if prev is not None and prev.joint is not None:
                j = prev.joint
                out.append(f'  <joint name="{joint_name(joint_no)}" type="revolute"><parent link="{escape(parent)}"/>'
                           f'<child link="{escape(lk)}"/>{origin(parent_T)}<axis xyz="0 0 1"/>'
                           f'<limit lower="{j.lower:.17g}" upper="{j.upper:.17g}" '
                           f'effort="{_finite(j.peak_torque, 1e6):.17g}" '
                           f'velocity="{_finite(j.max_velocity, 1e3):.17g}"/></joint>')
                joint_no += 1
            else:
                out.append(f'  <joint name="fixed_{k}" type="fixed"><parent link="{escape(parent)}"/>'
                           f'<child link="{escape(lk)}"/>{origin(parent_T)}</joint>')
            parent, parent_T = lk, m.transform.matrix
        out.append(f'  <link name="{self.TIP}"/>')
        out.append(f'  <joint name="tip_joint" type="fixed"><parent link="{escape(parent)}"/>'
                   f'<child link="{self.TIP}"/>{origin(parent_T)}</joint>')
        out.append('</robot>')
        return "\n".join(out) + "\n"

    def export_urdf(self, path: str | Path) -> Path:
        path = Path(path)
        atomic_write(path, self.urdf())
        return path


class CollisionChecker:
    """Exact self- and obstacle-collision queries of one robot in one environment (pinocchio + coal).

    Owns its Data and GeometryData: one checker per thread.
    """

    def __init__(self, robot: Robot, obstacles: tuple = ()):
        self.robot = robot
        gm = robot.geometry_model.copy()
        n_robot = len(gm.geometryObjects)
        for i, b in enumerate(obstacles):
            gm.addGeometryObject(pin.GeometryObject(f"obstacle_{i}_{b.kind}", 0, _se3(b.placement), b.coal()))
        for i in range(len(obstacles)):
            for r in range(n_robot):
                gm.addCollisionPair(pin.CollisionPair(r, n_robot + i))
        self.geometry_model = gm
        self.model = robot.model
        self.data = self.model.createData()
        self.geometry_data = pin.GeometryData(gm)
        for req in self.geometry_data.collisionRequests:
            req.security_margin = 0.0

    @property
    def n_pairs(self) -> int:
        return len(self.geometry_model.collisionPairs)

    def collides(self, q) -> bool:
        if self.n_pairs == 0:
            return False
        return bool(pin.computeCollisions(self.model, self.data, self.geometry_model, self.geometry_data,
                                          np.asarray(q, dtype=float), True))

    def penetration(self, q) -> float:
        """Worst interpenetration depth (m, >= 0) over all checked pairs; 0 when nothing touches."""
        if self.n_pairs == 0:
            return 0.0
        pin.computeDistances(self.model, self.data, self.geometry_model, self.geometry_data, np.asarray(q, float))
        d = min(r.min_distance for r in self.geometry_data.distanceResults)
        return max(0.0, -float(d))
