"""The arrangement's geometry as inputs of the universal network (`geometry`): what holds for any kit, which a
network does not learn to compute across kits (docs/any-kit.md: the network without it ranked complete robots of
unseen kits at AUC 0.72, a few steps of least squares at 0.89).

- `chain_summary` (`kinematics=true`): the shoulder, the end at zero angles and the target against them;

- `completion_tables`: per (length, last module), the most offset and the most joints that a completion of the
  arrangement can still append (`modsyn.bounds.Completions`);
- `relaxed_reach`: how close the arrangement so far brings its end to a target's position and tool axis when its
  joints move within their limits: damped least squares from fixed starts; obstacles, torque and the tool still to
  come are ignored (the network learns what they add);
- `static_load`: with `statics`, how near the arm's joints are to their peak torque holding it still in the pose the
  least squares found, with the modules so far and with the least mass a completion must add hung at the tip (the
  joint a light wrist would be overloaded in, which reach alone does not see);
- `reach_inputs` (`reach=true`): these, per (arrangement, target), as the network reads them (`REACH`, + `STATICS`,
  numbers);
- `geometry`: the summary and the reach inputs of a network's form, from one chain built per arrangement.

Everything is read from module feature vectors (`features.py`), never from a module's index or name, so the inputs
are the same for a permuted or renamed catalogue.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from modsyn.bounds import GRAVITY, Completions
from modsyn.module import KINDS

KINEMATIC = 13      # the chain summary: shoulder, end, tool axis (3 each), distance, length past, surplus, height
REACH = 6           # position error, axis error, offset a completion can add, their difference, joints: to add, so far
LENGTHS = 17        # arrangement lengths 0..16 the tables hold (the universal network's n_max is 16)
STARTS = 4          # least-squares starts per (arrangement, target): the middle of the limits, then fixed draws
ITERATIONS = 15
AXIS_WEIGHT = 0.3   # m per unit of axis error (1 - n . n_target) in the least squares
DAMPING = 1e-3
MAX_STEP = 0.5      # rad per joint and iteration: larger steps of a linearisation overshoot
JOINT_SCALE = 8.0   # joint counts enter the network divided by this
STATICS = 2         # torque over peak torque, worst joint: of the modules so far; with a completion's least mass
MAX_LOAD = 4.0      # torque ratios enter the network clipped here: past it, every ratio means "far too weak"
DOWN = np.array([0.0, 0.0, -1.0])  # gravity in the base's frame, unless the caller says otherwise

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


class Chains(NamedTuple):
    """Arrangements given as module features, in `modsyn.chain.Chain`'s form (T_tip = F0 Rz(q1) F1 ... Rz(qn) Fn),
    padded to J joints fixed at 0 with identity transforms and infinite peak torque."""

    fixed: np.ndarray   # B x (J+1) x 4 x 4
    lower: np.ndarray   # B x J
    upper: np.ndarray   # B x J
    peak: np.ndarray    # B x J, Nm
    joints: np.ndarray  # B
    body: np.ndarray    # B x L: the body each module's mass is on (`Chain.inertias`': an actuator's, the one before)
    com: np.ndarray     # B x L x 3, in that body's frame
    mass: np.ndarray    # B x L, kg (0 past the arrangement's end)


def chains_of(sequence: np.ndarray, lengths: np.ndarray) -> Chains:
    """The chains of arrangements given as module features (B x L x F, rows past `lengths` ignored)."""
    B = len(sequence)
    lengths = np.asarray(lengths)
    L = int(lengths.max(initial=0))
    on = np.arange(L)[None, :] < lengths[:, None]
    actuator = (sequence[:, :L, _ACTUATOR] > 0.5) & on
    joints = actuator.sum(1)
    J = int(joints.max(initial=0))
    fixed = np.broadcast_to(_EYE, (B, J + 1, 4, 4)).copy()
    lower, upper, peak = np.zeros((B, J)), np.zeros((B, J)), np.full((B, J), np.inf)
    body, com = np.zeros((B, L), dtype=np.int64), np.zeros((B, L, 3))
    mass = np.where(on, sequence[:, :L, _K + 12], 0.0).astype(np.float64)
    T = np.broadcast_to(_EYE, (B, 4, 4)).copy()
    count = np.zeros(B, dtype=np.int64)
    rows = np.arange(B)
    M = module_transforms(sequence[:, :L].astype(np.float64))
    for i in range(L):
        body[:, i] = count
        com[:, i] = (T[:, :3, :3] @ sequence[:, i, _K + 13:_K + 16, None].astype(np.float64))[..., 0] + T[:, :3, 3]
        T[on[:, i]] = T[on[:, i]] @ M[on[:, i], i]
        a = np.flatnonzero(actuator[:, i])
        if len(a):
            fixed[a, count[a]] = T[a]
            lower[a, count[a]] = sequence[a, i, _K + 9] * np.pi
            upper[a, count[a]] = sequence[a, i, _K + 10] * np.pi
            peak[a, count[a]] = 10.0 ** sequence[a, i, _K + 11].astype(np.float64)
            T[a] = _EYE
            count[a] += 1
    fixed[rows, count] = T
    return Chains(fixed, lower, upper, peak, joints, body, com, mass)


def _tip_and_axes(fixed, q, bodies: bool = False):
    """Tip poses (B x 4 x 4) and each joint's frame (B x J x 4 x 4) at angles q (B x J); with `bodies`, also each
    body's frame (B x (J+1) x 4 x 4: body 0's is the base's, body j's joint j's frame turned by q_j)."""
    T = fixed[:, 0]
    frames = np.empty(q.shape + (4, 4))
    out = np.broadcast_to(_EYE, (len(q), q.shape[1] + 1, 4, 4)).copy() if bodies else None
    c, s = np.cos(q)[..., None], np.sin(q)[..., None]
    for j in range(q.shape[1]):
        frames[:, j] = T
        turned = T.copy()  # T Rz(q_j): the frame's x and y columns turn about its z
        turned[:, :, 0] = c[:, j] * T[:, :, 0] + s[:, j] * T[:, :, 1]
        turned[:, :, 1] = c[:, j] * T[:, :, 1] - s[:, j] * T[:, :, 0]
        if bodies:
            out[:, j + 1] = turned
        T = turned @ fixed[:, j + 1]
    return (T, frames, out) if bodies else (T, frames)


def _cross(a, b):
    """np.cross over the last axis, without its axis bookkeeping (most of its time on these small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def _bucket(J: int) -> int:
    """The joint count of the compiled descent that serves chains of J joints (padded to it)."""
    return next(b for b in (2, 4, 6, 8, 12, 16, J) if b >= J)


def _descent(j_max: int):
    """The damped least squares of `relaxed_reach` (its `ITERATIONS` steps, then the errors) as one compiled CasADi
    function of columns [q0 (J); F (12 (J+1), `modsyn.casadi_chain`'s layout); target (6); lower (J); upper (J)]
    -> [q; position error; axis error], for chains padded to J = j_max joints (kept by `casadi_chain.compiled`)."""
    import casadi as ca

    from modsyn import casadi_chain as cc
    name = f"relaxed_reach_j{j_max}_i{ITERATIONS}"

    def build():
        x = ca.SX.sym("x", j_max + 12 * (j_max + 1) + 6 + 2 * j_max)
        q, o = x[:j_max], j_max
        F = [(ca.reshape(x[o + 12 * i:o + 12 * i + 9], 3, 3), x[o + 12 * i + 9:o + 12 * i + 12])
             for i in range(j_max + 1)]
        o += 12 * (j_max + 1)
        p_t, n_t = x[o:o + 3], x[o + 3:o + 6]
        lo, hi = x[o + 6:o + 6 + j_max], x[o + 6 + j_max:o + 6 + 2 * j_max]
        for _ in range(ITERATIONS):
            bodies, (R, p) = cc.forward(q, F, j_max)
            n = R[:, 2]
            residual = ca.vertcat(p - p_t, AXIS_WEIGHT * (n - n_t))
            # joint j turns body j+1 about its z axis, through its origin
            jac = ca.horzcat(*[ca.vertcat(ca.cross(Rb[:, 2], p - tb), AXIS_WEIGHT * ca.cross(Rb[:, 2], n))
                               for Rb, tb in bodies[1:]])
            step = _cholesky_solve(jac @ jac.T + DAMPING * ca.SX.eye(6), residual)
            dq = -(jac.T @ step)
            q = ca.fmin(ca.fmax(q + ca.fmin(ca.fmax(dq, -MAX_STEP), MAX_STEP), lo), hi)
        _, (R, p) = cc.forward(q, F, j_max)
        n = R[:, 2]
        return ca.Function(name, [x], [ca.vertcat(q, ca.norm_2(p - p_t), 1.0 - ca.dot(n, n_t))])

    # -O1: twice as fast as -O0 here, for 2-4 s of compiling once per machine; found by this file's and the chain's
    # text, so a process that finds it never builds the graph
    return cc.compiled(build, optimize=True, name=name, sources=(__file__, cc.__file__))


@lru_cache(maxsize=64)
def _mapped(j_max: int, columns: int):
    """`_descent(j_max)` over that many columns (a search asks for the same count at every node)."""
    return _descent(j_max).map(columns)


def _cholesky_solve(A, b):
    """A^-1 b for a symmetric positive definite SX matrix, by Cholesky: a tenth of the code `ca.solve`'s QR
    generates for it."""
    import casadi as ca
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            acc = A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))
            L[i][j] = ca.sqrt(acc) if i == j else acc / L[j][j]
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))) / L[i][i]
    return ca.vertcat(*x)


def relaxed_reach(fixed, lower, upper, targets, joints=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position error (m), axis error 1 - n . n_target, joint angles B x J) of the best of `STARTS` damped
    least-squares descents (`_descent`), per chain (B) and its target (B x 6: position, axis). Compiled: in numpy,
    a search's 10 targets cost 4 ms per node, nearly all of it per-operation overhead; in C, 1 ms. With each chain's
    joint count (`joints`, B), each is solved padded to its own count's `_bucket`: then a row's result, to the last
    bit, does not depend on the rows beside it (a batch split over Ray workers gives what it gives whole), and short
    chains are not padded to the longest one's size."""
    if joints is None:
        return _relaxed_reach(fixed, lower, upper, targets)
    B, J = lower.shape
    pe, ae, q = np.zeros(B), np.zeros(B), np.zeros((B, J))
    size = np.array([_bucket(int(j)) for j in joints], dtype=np.int64)
    for b in np.unique(size):
        rows, j = np.flatnonzero(size == b), min(int(b), J)  # every row here has at most j joints: the rest is padding
        pe[rows], ae[rows], q[rows, :j] = _relaxed_reach(fixed[rows, :j + 1], lower[rows, :j], upper[rows, :j],
                                                         targets[rows])
    return pe, ae, q


def _relaxed_reach(fixed, lower, upper, targets):
    from modsyn import casadi_chain as cc
    B, J = lower.shape
    S, jm = STARTS, _bucket(J)
    if not B:
        return np.zeros(0), np.zeros(0), np.zeros((0, J))
    F = np.broadcast_to(_EYE, (B, jm + 1, 4, 4)).copy()
    F[:, :J + 1] = fixed
    packed = np.concatenate([np.swapaxes(F[..., :3, :3], -1, -2).reshape(B, jm + 1, 9), F[..., :3, 3]],
                            -1).reshape(B, -1)
    lo, hi = np.zeros((B, jm)), np.zeros((B, jm))
    lo[:, :J], hi[:, :J] = lower, upper
    q0 = np.zeros((B, S, jm))
    q0[:, :, :J] = lower[:, None] + _FRACTIONS[None, :, :J] * (upper - lower)[:, None]
    columns = np.concatenate([q0, np.repeat(np.concatenate([packed, targets[:, :6], lo, hi], 1)[:, None], S, 1)],
                             2).reshape(B * S, -1)
    out = cc.call(_mapped(jm, B * S), columns.T)[0].T.reshape(B, S, jm + 2)
    pe, ae = out[..., jm], out[..., jm + 1]
    best = (pe + AXIS_WEIGHT * ae).argmin(1)
    rows = np.arange(B)
    return pe[rows, best], ae[rows, best], out[rows, best, :J]


def geometry_width(kinematics: bool, reach: bool, statics: bool = False) -> int:
    """How many numbers `geometry` gives per (arrangement, target) for a network of that form."""
    return (KINEMATIC if kinematics else 0) + ((REACH + (STATICS if statics else 0)) if reach else 0)


def chain_summary(chains: Chains, sequence, lengths, targets) -> np.ndarray:
    """B x KINEMATIC: the shoulder (the first joint's frame, fixed whatever the angles; the arm's end while it has no
    joint), the end's position and tool axis at zero angles, and the target against the shoulder: its distance d,
    the length L of every offset past the shoulder (no angles carry the tip farther than L from it), the surplus
    L - d, and its height over the shoulder."""
    F = chains.fixed
    end = _tip_and_axes(F, np.zeros((len(F), F.shape[1] - 1)))[0]  # at zero angles
    shoulder = F[:, 0, :3, 3]
    L = sequence.shape[1]
    on = np.arange(L)[None, :] < np.asarray(lengths)[:, None]
    actuator = (sequence[:, :, _ACTUATOR] > 0.5) & on
    after = (np.arange(L)[None, :] > actuator.argmax(1)[:, None]) & actuator.any(1)[:, None] & on
    beyond = (np.linalg.norm(sequence[..., _K:_K + 3].astype(np.float64), axis=-1) * after).sum(1)
    gap = np.linalg.norm(targets[:, :3] - shoulder, axis=1)
    return np.concatenate([shoulder, end[:, :3, 3], end[:, :3, 2], np.stack([gap, beyond, beyond - gap], 1),
                           (targets[:, 2] - shoulder[:, 2])[:, None]], 1)


def static_load(chains: Chains, q, tip_mass, down=DOWN) -> np.ndarray:
    """max_j |tau_j| / peak_j (B, or K x B for K tip masses K x B): the static torque of each joint holding the
    chains still at angles q (B x J) against gravity (`down`, a unit vector in the base's frame, times 9.81) with
    `tip_mass` (kg) at the tip, over its actuator's peak torque. tau_j = z_j . ((S_j - M_j o_j) x g), with M_j and
    S_j the mass and first moment of everything past joint j (`Chain`'s bodies j+1 .. n and the tip mass)."""
    B, J = q.shape
    tip_mass = np.asarray(tip_mass, dtype=np.float64)
    if not J:
        return np.zeros(tip_mass.shape)
    tip, frames, bodies = _tip_and_axes(chains.fixed, q, bodies=True)
    rows = np.arange(B)[:, None]
    world = (bodies[rows, chains.body, :3, :3] @ chains.com[..., None])[..., 0] + bodies[rows, chains.body, :3, 3]
    mass = np.zeros((B, J + 1))
    moment = np.zeros((B, J + 1, 3))
    np.add.at(mass, (rows, chains.body), chains.mass)
    np.add.at(moment, (rows, chains.body), chains.mass[..., None] * world)
    # what joint j holds: bodies j+1 .. J (a padded joint has nothing past it but a zero mass), and the tip mass,
    # which is past every joint of the chain
    M = np.cumsum(mass[:, ::-1], 1)[:, ::-1][:, 1:]
    S = np.cumsum(moment[:, ::-1], 1)[:, ::-1][:, 1:]
    past = np.arange(J)[None, :] < chains.joints[:, None]
    M = M + tip_mass[..., None] * past
    S = S + (tip_mass[..., None] * past)[..., None] * tip[:, None, :3, 3]
    z, o = frames[:, :, :3, 2], frames[:, :, :3, 3]
    tau = (z * _cross(S - M[..., None] * o, GRAVITY * np.broadcast_to(down, S.shape))).sum(-1)
    return (np.abs(tau) / chains.peak).max(-1)


def completion_tables(module_set, size: int | None = None) -> np.ndarray:
    """LENGTHS x size x 3 for one catalogue (`size` >= its module count; padding rows 0): at [length, last], the
    largest offset sum, the most joints and the least mass that the modules of a completion can append
    (`modsyn.bounds.Completions`, the dynamic programming over the connection rule); 0 for a complete arrangement or
    one nothing completes; the row of length 0, whatever `last`, is the root's."""
    c = Completions.of(module_set)
    table = np.zeros((LENGTHS, size or len(module_set), 3), dtype=np.float32)
    for last, length in c.states():
        left = (c.max_reach(last, length), c.max_joints(last, length), c.min_cost(last, length, 0.0, 1.0))
        left = left if np.isfinite(left[0]) else (0.0, 0.0, 0.0)
        if last is None:
            table[0] = left
        elif length < LENGTHS:
            table[length, last] = left
    return table


def reach_inputs(sequence, lengths, last, targets, tables, statics: bool = False, payload=0.0,
                 down=DOWN) -> np.ndarray:
    """B x REACH (+ STATICS with `statics`): `geometry` of a network with reach inputs and no chain summary."""
    return geometry(sequence, lengths, last, targets, tables, False, True, statics, payload, down)


def geometry(sequence, lengths, last, targets, tables, kinematics: bool = False, reach: bool = True,
             statics: bool = False, payload=0.0, down=DOWN) -> np.ndarray:
    """B x `geometry_width`: [chain summary (`kinematics`) | reach inputs (`reach`) | static loads (`statics`)] of
    arrangements (module features B x L x F, `lengths`, index of the last module `last`) at their targets (B x 6, in
    the base's frame). `tables`: each arrangement's catalogue tables (B x LENGTHS x M x 3, or one LENGTHS x M x 3
    shared; reach inputs only); `payload` (kg, B or one) and gravity's direction in the base's frame (`down`) enter
    the static loads. One arrangement (a row of `sequence`, one length and last) is read as that arrangement at
    every target: its chain is built once."""
    targets = np.asarray(targets, dtype=np.float64)
    lengths = np.asarray(lengths)
    if len(sequence) == 1:
        chains = Chains(*(np.repeat(a, len(targets), 0) for a in chains_of(sequence, lengths)))
        sequence = np.repeat(sequence, len(targets), 0)
        lengths, last = np.repeat(lengths, len(targets)), np.repeat(np.asarray(last), len(targets))
    else:
        chains = chains_of(sequence, lengths)
    x = [chain_summary(chains, sequence, lengths, targets)] if kinematics else []
    if reach:
        pe, ae, q = relaxed_reach(chains.fixed, chains.lower, chains.upper, targets, chains.joints)
        rows = np.arange(len(lengths))
        idx = np.minimum(lengths, LENGTHS - 1), np.maximum(np.asarray(last), 0)
        left = tables[idx] if tables.ndim == 3 else tables[rows, idx[0], idx[1]]
        x.append(np.stack([pe, ae, left[:, 0], pe - left[:, 0], left[:, 1] / JOINT_SCALE, chains.joints / JOINT_SCALE],
                          1))
        if statics:
            payload = np.broadcast_to(np.asarray(payload, dtype=np.float64), lengths.shape)
            x.append(np.minimum(static_load(chains, q, np.stack([payload, payload + left[:, 2]]), down), MAX_LOAD).T)
    return np.concatenate(x, 1).astype(np.float32) if x else np.zeros((len(targets), 0), dtype=np.float32)
