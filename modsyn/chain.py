"""The kinematic chain of an arrangement: one description that feeds pinocchio, coal, CasADi and the URDF.

Bodies: body 0 is fixed to the world; body j (j >= 1) is everything between joint j and joint j+1. Joint j's frame
is the output frame of the j-th actuator at zero angle. FK of the tip:

    T_tip(q) = F[0] Rz(q_1) F[1] Rz(q_2) ... Rz(q_n) F[n]

where F[j] is the fixed transform from body j's frame to the next joint frame (or to the tip, for j = n).

A base pose B (the task's, 4x4; identity by default) places body 0 in the world: F[0], and the shapes, inertias and
module frames of body 0, are then B times their pose on the base, so every model built from the chain stands there.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .arrangement import Arrangement
from .module import Shape


@dataclass(frozen=True)
class PlacedInertia:
    module: int            # position of the module in the arrangement
    body: int
    mass: float
    com: np.ndarray        # in the body frame
    inertia: np.ndarray    # 3x3 about the com, in body-frame axes


@dataclass(frozen=True)
class PlacedShape:
    module: int
    body: int
    shape: Shape
    pose: np.ndarray       # 4x4 in the body frame


@dataclass(frozen=True, eq=False)
class Chain:
    arrangement: Arrangement
    fixed: tuple[np.ndarray, ...]          # F[0..n], 4x4 each
    joint_modules: tuple[int, ...]         # arrangement position of each actuator
    inertias: tuple[PlacedInertia, ...]
    shapes: tuple[PlacedShape, ...]
    module_frames: tuple[tuple[int, np.ndarray], ...]  # (body, input-frame pose in body) per module
    base: np.ndarray | None = None         # the base pose in the world; None is the origin

    @classmethod
    def of(cls, arrangement: Arrangement, base=None) -> "Chain":
        fixed, joint_modules, inertias, shapes, frames = [], [], [], [], []
        body = 0
        T = np.eye(4) if base is None else np.array(base, dtype=float)
        for k, m in enumerate(arrangement.modules):
            frames.append((body, T.copy()))
            R = T[:3, :3]
            if m.mass > 0:
                inertias.append(PlacedInertia(k, body, m.mass, T[:3, :3] @ np.array(m.com) + T[:3, 3],
                                              R @ m.inertia_matrix @ R.T))
            for s in m.shapes:
                shapes.append(PlacedShape(k, body, s, T @ s.origin.matrix))
            T = T @ m.transform.matrix
            if m.joint is not None:
                fixed.append(T)
                joint_modules.append(k)
                body, T = body + 1, np.eye(4)
        fixed.append(T)
        return cls(arrangement, tuple(fixed), tuple(joint_modules), tuple(inertias), tuple(shapes), tuple(frames),
                   None if base is None else np.array(base, dtype=float))

    @property
    def n_joints(self) -> int:
        return len(self.joint_modules)

    @cached_property
    def joints(self):
        mods = self.arrangement.modules
        return tuple(mods[k].joint for k in self.joint_modules)

    @cached_property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @cached_property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @cached_property
    def peak_torque(self) -> np.ndarray:
        return np.array([j.peak_torque for j in self.joints])

    @property
    def total_mass(self) -> float:
        return float(sum(i.mass for i in self.inertias))

    @cached_property
    def reach(self) -> float:
        """An upper bound on the distance from the base origin to the tip: the sum of the fixed offsets."""
        first = self.fixed[0] if self.base is None else np.linalg.solve(self.base, self.fixed[0])
        return float(np.linalg.norm(first[:3, 3]) + sum(np.linalg.norm(F[:3, 3]) for F in self.fixed[1:]))

    def fk(self, q) -> np.ndarray:
        """Tip pose by the chain product (plain numpy; the reference the other models are checked against)."""
        q = np.asarray(q, dtype=float)
        T = self.fixed[0].copy()
        for j in range(self.n_joints):
            c, s = np.cos(q[j]), np.sin(q[j])
            Rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
            T = T @ Rz @ self.fixed[j + 1]
        return T


def within_torque_limits(torques, peak_torque, margin: float = 1.0) -> bool:
    """The torque-limit test of every check and evaluator: each |tau_j| within margin x its actuator's peak torque
    (an infinite peak never binds)."""
    return bool(np.all(np.abs(np.asarray(torques, dtype=float)) <= np.asarray(peak_torque, dtype=float) * margin))


def torque_overload(torques, peak_torque, margin: float = 1.0) -> float:
    """The largest relative overload max_j |tau_j| / (margin x peak_j) - 1, or 0 when all are within limits."""
    limit = np.asarray(peak_torque, dtype=float) * margin
    return float(np.max(np.abs(np.asarray(torques, dtype=float)) / limit - 1.0, initial=0.0))
