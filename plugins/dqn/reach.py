"""What an arrangement can still reach, as inputs of the universal network (`reach=true`): geometry that holds for
any kit, which a network does not learn to compute across kits (BENCHMARKS.md, "Any kit": the network without it
ranked complete robots of unseen kits at AUC 0.72, a few steps of least squares at 0.89).

- `completion_tables`: per (length, last module), the most offset and the most joints that a completion of the
  arrangement can still append (`modsyn.bounds.Completions`);
- `relaxed_reach`: how close the arrangement so far brings its end to a target's position and tool axis when its
  joints move within their limits: damped least squares from fixed starts; obstacles, torque and the tool still to
  come are ignored (the network learns what they add);
- `reach_inputs`: both, per (arrangement, target), as the network reads them (`REACH` numbers).

Everything is read from module feature vectors (`features.py`), never from a module's index or name, so the inputs
are the same for a permuted or renamed catalogue.
"""
from __future__ import annotations

import numpy as np

from modsyn.bounds import Completions
from modsyn.module import KINDS

REACH = 6           # position error, axis error, offset a completion can add, their difference, joints: to add, so far
LENGTHS = 17        # arrangement lengths 0..16 the tables hold (the universal network's n_max is 16)
STARTS = 4          # least-squares starts per (arrangement, target): the middle of the limits, then fixed draws
ITERATIONS = 15
AXIS_WEIGHT = 0.3   # m per unit of axis error (1 - n . n_target) in the least squares
DAMPING = 1e-3
MAX_STEP = 0.5      # rad per joint and iteration: larger steps of a linearisation overshoot
JOINT_SCALE = 8.0   # joint counts enter the network divided by this

_K = len(KINDS)
_ACTUATOR = KINDS.index("actuator")
_EYE = np.eye(4)
_FRACTIONS = np.vstack([np.full(LENGTHS, 0.5), np.random.default_rng(20261218).random((STARTS - 1, LENGTHS))])


def module_transforms(features: np.ndarray) -> np.ndarray:
    """... x 4 x 4 output transforms of modules from their feature vectors (translation, z and x axes)."""
    t, z, x = features[..., _K:_K + 3], features[..., _K + 3:_K + 6], features[..., _K + 6:_K + 9]
    T = np.zeros(features.shape[:-1] + (4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = x, _cross(z, x), z, t
    T[..., 3, 3] = 1.0
    return T


def chains_of(sequence: np.ndarray, lengths: np.ndarray):
    """(fixed B x (J+1) x 4 x 4, lower B x J, upper B x J, joints B) of arrangements given as module features
    (B x L x F, rows past `lengths` ignored), in `modsyn.chain.Chain`'s form: T_tip = F0 Rz(q1) F1 ... Rz(qn) Fn.
    Arrangements with fewer than J joints are padded with joints fixed at 0 and identity transforms."""
    B = len(sequence)
    lengths = np.asarray(lengths)
    L = int(lengths.max(initial=0))
    actuator = (sequence[:, :L, _ACTUATOR] > 0.5) & (np.arange(L)[None, :] < lengths[:, None])
    joints = actuator.sum(1)
    J = int(joints.max(initial=0))
    fixed = np.broadcast_to(_EYE, (B, J + 1, 4, 4)).copy()
    lower, upper = np.zeros((B, J)), np.zeros((B, J))
    T = np.broadcast_to(_EYE, (B, 4, 4)).copy()
    count = np.zeros(B, dtype=np.int64)
    rows = np.arange(B)
    M = module_transforms(sequence[:, :L].astype(np.float64))
    for i in range(L):
        on = i < lengths
        T[on] = T[on] @ M[on, i]
        a = np.flatnonzero(actuator[:, i])
        if len(a):
            fixed[a, count[a]] = T[a]
            lower[a, count[a]] = sequence[a, i, _K + 9] * np.pi
            upper[a, count[a]] = sequence[a, i, _K + 10] * np.pi
            T[a] = _EYE
            count[a] += 1
    fixed[rows, count] = T
    return fixed, lower, upper, joints


def _tip_and_axes(fixed, q):
    """Tip poses (B x 4 x 4) and each joint's frame (B x J x 4 x 4) at angles q (B x J)."""
    T = fixed[:, 0]
    frames = np.empty(q.shape + (4, 4))
    c, s = np.cos(q)[..., None], np.sin(q)[..., None]
    for j in range(q.shape[1]):
        frames[:, j] = T
        turned = T.copy()  # T Rz(q_j): the frame's x and y columns turn about its z
        turned[:, :, 0] = c[:, j] * T[:, :, 0] + s[:, j] * T[:, :, 1]
        turned[:, :, 1] = c[:, j] * T[:, :, 1] - s[:, j] * T[:, :, 0]
        T = turned @ fixed[:, j + 1]
    return T, frames


def _cross(a, b):
    """np.cross over the last axis, without its axis bookkeeping (most of its time on these small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def relaxed_reach(fixed, lower, upper, targets) -> tuple[np.ndarray, np.ndarray]:
    """(position error (m), axis error 1 - n . n_target) of the best of `STARTS` damped least-squares descents, per
    chain (B) and its target (B x 6: position, axis)."""
    B, J = lower.shape
    S = STARTS
    F = np.repeat(fixed, S, 0)
    lo, hi = np.repeat(lower, S, 0), np.repeat(upper, S, 0)
    p_t, n_t = np.repeat(targets[:, :3], S, 0), np.repeat(targets[:, 3:6], S, 0)
    q = lo + np.tile(_FRACTIONS[:, :J], (B, 1)) * (hi - lo)
    eye = DAMPING * np.eye(6)
    for it in range(ITERATIONS + 1 if J else 1):
        T, frames = _tip_and_axes(F, q)
        p, n = T[:, :3, 3], T[:, :3, 2]
        if it == ITERATIONS or not J:
            break
        residual = np.concatenate([p - p_t, AXIS_WEIGHT * (n - n_t)], 1)
        z, o = frames[:, :, :3, 2], frames[:, :, :3, 3]
        jac = np.concatenate([_cross(z, p[:, None] - o), AXIS_WEIGHT * _cross(z, n[:, None])], 2)  # BS x J x 6
        step = np.linalg.solve(np.swapaxes(jac, 1, 2) @ jac + eye, residual[..., None])[..., 0]  # J J^T y = r
        dq = -(jac @ step[..., None])[..., 0]
        q = np.clip(q + np.clip(dq, -MAX_STEP, MAX_STEP), lo, hi)
    pe = np.linalg.norm(p - p_t, axis=1).reshape(B, S)
    ae = (1.0 - (n * n_t).sum(1)).reshape(B, S)
    best = (pe + AXIS_WEIGHT * ae).argmin(1)
    return pe[np.arange(B), best], ae[np.arange(B), best]


def completion_tables(module_set, size: int | None = None) -> np.ndarray:
    """LENGTHS x size x 2 for one catalogue (`size` >= its module count; padding rows 0): at [length, last], the
    largest offset sum and the most joints that the modules of a completion can append (`modsyn.bounds.Completions`,
    the dynamic programming over the connection rule); 0 for a complete arrangement or one nothing completes; the
    row of length 0, whatever `last`, is the root's."""
    c = Completions.of(module_set)
    table = np.zeros((LENGTHS, size or len(module_set), 2), dtype=np.float32)
    for last, length in c.states():
        left = (c.max_reach(last, length), c.max_joints(last, length))
        left = left if np.isfinite(left[0]) else (0.0, 0.0)
        if last is None:
            table[0] = left
        elif length < LENGTHS:
            table[length, last] = left
    return table


def reach_inputs(sequence, lengths, last, targets, tables) -> np.ndarray:
    """B x REACH network inputs of arrangements (module features B x L x F, `lengths`, index of the last module
    `last`) at their targets (B x 6, in the base's frame), with each arrangement's catalogue tables (B x LENGTHS x M x
    2, or one LENGTHS x M x 2 shared)."""
    lengths = np.asarray(lengths)
    fixed, lower, upper, joints = chains_of(sequence, lengths)
    pe, ae = relaxed_reach(fixed, lower, upper, np.asarray(targets, dtype=np.float64))
    rows = np.arange(len(lengths))
    idx = np.minimum(lengths, LENGTHS - 1), np.maximum(np.asarray(last), 0)
    left = tables[idx] if tables.ndim == 3 else tables[rows, idx[0], idx[1]]
    return np.stack([pe, ae, left[:, 0], pe - left[:, 0], left[:, 1] / JOINT_SCALE, joints / JOINT_SCALE],
                    1).astype(np.float32)
