"""Rotations as 3x3 matrices: checking them, quaternions ([w, x, y, z], scalar first), the geodesic angle between two
rotations, and rigid 4x4 transforms. One home for the orientation maths of targets, base poses and obstacles."""
from __future__ import annotations

import math

import numpy as np

ORTHO_TOL = 1e-6   # |R R^T - I| a rotation read from a file may show (9-digit decimals); it is re-orthonormalised


def quaternion_matrix(q) -> np.ndarray:
    """The rotation of a quaternion [w, x, y, z] (normalised first; Hamilton convention, as Eigen and pinocchio)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotation_problem(R) -> str | None:
    """Why `R` is not a rotation matrix (None when it is one, within ORTHO_TOL)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        return f"expected a 3x3 matrix, got shape {list(R.shape)}"
    if not np.all(np.isfinite(R)):
        return "numbers must be finite"
    if np.abs(R @ R.T - np.eye(3)).max() > ORTHO_TOL:
        return "not orthonormal (R R^T != I)"
    if np.linalg.det(R) < 0:
        return "a reflection (det R = -1), not a rotation"
    return None


def orthonormal(R) -> np.ndarray:
    """The nearest rotation to an almost-rotation; one that is already exact (1e-12) is kept bit for bit, so files
    round-trip."""
    R = np.array(R, dtype=float)
    if np.abs(R @ R.T - np.eye(3)).max() <= 1e-12:
        return R
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def angle_between(Ra, Rb) -> float:
    """Geodesic angle (rad, in [0, pi]) of Ra^T Rb; atan2 keeps it accurate near 0, where acos is not."""
    M = np.asarray(Ra, dtype=float).T @ np.asarray(Rb, dtype=float)
    c = (np.trace(M) - 1.0) / 2.0
    s = 0.5 * math.sqrt((M[2, 1] - M[1, 2]) ** 2 + (M[0, 2] - M[2, 0]) ** 2 + (M[1, 0] - M[0, 1]) ** 2)
    return float(math.atan2(s, c))


def transform(R=None, p=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def rotation_about(axis) -> np.ndarray:
    """A rotation whose z axis is `axis` (unit); its x and y axes are any completion (for a cylinder, which is
    symmetric about its axis)."""
    z = np.asarray(axis, dtype=float)
    z = z / np.linalg.norm(z)
    if abs(z[2]) > 1 - 1e-12:
        return np.eye(3) if z[2] > 0 else np.diag([1.0, -1.0, -1.0])
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])
