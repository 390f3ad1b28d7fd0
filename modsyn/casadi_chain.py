"""Generic CasADi functions of a serial chain, for IK and NLP heuristics.

The chain is not baked in: the fixed transforms F[0..J] and the joint bounds are function inputs, so one function
(compiled once per machine and cached on disk) serves every arrangement with at most J joints. A chain with fewer
joints is padded with identity transforms and joints bounded to [0, 0].

Layout of one problem's parameter column `P` (see `problem_params`):
    F (12 (J+1): rotation column-major, then translation) | target (10: p, n, x, w_x) | lower (J) | upper (J)
    | w_axis (1) | body radius (J+1) | body active (J+1) | obstacles (17 B, see `obstacle_params`)

The pose residual is [p_EE - p; w_axis (n_EE - n); w_x (x_EE - x)], n and x the z and x axes of the tool frame: a
position + axis target has w_x = 0; a full-pose target has w_axis = w_x = w_rot, and the two axes fix the rotation
(the residual's norm is w_rot 2 sin(theta / 2) sqrt(2 - u_x^2 - u_z^2), theta the geodesic angle to the target and u
the axis of the error rotation). Three rows more than the position + axis form instead of nine: the pose-only step
is the one every evaluation runs.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

POINTS_PER_BODY = 2   # collision points along each body's segment (IK-time approximation; coal decides after)
LAMBDA0 = 1e-2        # initial Levenberg-Marquardt damping
FAR = 1e3             # centre of padding obstacles
TARGET = 10           # p, n, x axis, w_x
OBSTACLE = 17         # centre, R (column-major), half-extents, rounding, cylinder flag


def n_params(j_max: int, n_boxes: int) -> int:
    return 12 * (j_max + 1) + TARGET + 2 * j_max + 1 + 2 * (j_max + 1) + OBSTACLE * n_boxes


def obstacle_params(o) -> np.ndarray:
    """One obstacle as a rounded box in its own frame: a box is (half-sizes, 0), a sphere (0, radius); a cylinder
    measures its radial distance in the first coordinate (flag 1), with half-extents (radius, FAR, length / 2)."""
    col = np.zeros(OBSTACLE)
    col[:3] = o.center
    col[3:12] = np.asarray(o.rotation, dtype=float).reshape(-1, order="F")
    if o.kind == "sphere":
        col[15] = o.radius
    elif o.kind == "cylinder":
        col[12:15] = (o.radius, FAR, o.length / 2)
        col[16] = 1.0
    else:
        col[12:15] = np.asarray(o.size, dtype=float) / 2
    return col


def target_rows(targets, w_rot: float) -> np.ndarray:
    """N_T x 10 target block of `Target` values (x axis and w_x zero for position + axis targets)."""
    rows = np.zeros((len(targets), TARGET))
    for i, t in enumerate(targets):
        rows[i, :6] = t.vector
        if t.orientation is not None:
            rows[i, 6:9] = t.orientation[:, 0]
            rows[i, 9] = w_rot
    return rows


def _unpack(P, j_max: int, n_boxes: int):
    o = 0
    F = []
    for _ in range(j_max + 1):
        R = ca.reshape(P[o:o + 9], 3, 3)
        t = P[o + 9:o + 12]
        F.append((R, t))
        o += 12
    target = P[o:o + TARGET]; o += TARGET
    lb = P[o:o + j_max]; o += j_max
    ub = P[o:o + j_max]; o += j_max
    w_axis = P[o]; o += 1
    radius = P[o:o + j_max + 1]; o += j_max + 1
    active = P[o:o + j_max + 1]; o += j_max + 1
    boxes = [P[o + OBSTACLE * b:o + OBSTACLE * (b + 1)] for b in range(n_boxes)]
    return F, target, lb, ub, w_axis, radius, active, boxes


def forward(q, F, j_max):
    """Body frames (R, t) in the world, for body 0..J, and the tip (R, t)."""
    R, t = F[0]
    frames = [(ca.SX.eye(3), ca.SX.zeros(3))]
    for j in range(j_max):
        c, s = ca.cos(q[j]), ca.sin(q[j])
        Rz = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        R = R @ Rz
        frames.append((R, t))
        Rf, tf = F[j + 1]
        t = t + R @ tf
        R = R @ Rf
    return frames, (R, t)


def _pose_residual(q, F, target, w_axis, j_max):
    frames, (R, t) = forward(q, F, j_max)
    n = R[:, 2]
    return ca.vertcat(t - target[:3], w_axis * (n - target[3:6]), target[9] * (R[:, 0] - target[6:9])), frames, (R, t)


def _collision_residual(frames, tip, F, radius, active, boxes, j_max):
    """Per collision point: total interpenetration with the obstacles (the signed distance of a rounded box in the
    obstacle's frame; radial for cylinders); per far-apart point pair: their overlap."""
    points = []  # (body, position, radius)
    for b in range(j_max + 1):
        R, t = frames[b]
        end = t + R @ F[b][1] if b < j_max else tip[1]
        for k in range(POINTS_PER_BODY):
            s = (k + 0.5) / POINTS_PER_BODY
            points.append((b, t + s * (end - t), radius[b] * active[b]))
    res = []
    for b, c, r in points:
        pen = 0
        for ob in boxes:
            local = ca.reshape(ob[3:12], 3, 3).T @ (c - ob[:3])
            cyl = ob[16]
            radial = ca.sqrt(local[0] ** 2 + local[1] ** 2 + 1e-12)
            a = ca.vertcat(cyl * radial + (1 - cyl) * ca.fabs(local[0]), (1 - cyl) * ca.fabs(local[1]),
                           ca.fabs(local[2]))
            d = a - ob[12:15]
            outside = ca.norm_2(ca.fmax(d, 0) + 1e-12)
            inside = ca.fmin(ca.mmax(d), 0)
            pen = pen + ca.fmax(0, r - (outside + inside - ob[15]))
        res.append(pen)
    for i, (ba, ca_, ra) in enumerate(points):
        for bb, cb, rb in points[i + 1:]:
            if bb - ba >= 2:
                gap = ca.norm_2(ca_ - cb + 1e-12) - (ra + rb)
                res.append(ca.fmax(0, -gap) * active[ba] * active[bb])
    return ca.vertcat(*res)


def lm_step_name(j_max: int, n_boxes: int, collisions: bool) -> str:
    return f"lm_step_j{j_max}_b{n_boxes}_{'c' if collisions else 'p'}"


def lm_step(j_max: int, n_boxes: int, collisions: bool) -> ca.Function:
    """One damped Gauss-Newton step with step acceptance: x = [q; lambda; P] -> [q_next; lambda_next; P].

    The parameters ride along in the state so that `fold` can repeat the step without stacking them per step.
    """
    x = ca.SX.sym("x", j_max + 1 + n_params(j_max, n_boxes))
    q, lam, P = x[:j_max], x[j_max], x[j_max + 1:]
    F, target, lb, ub, w_axis, radius, active, boxes = _unpack(P, j_max, n_boxes)

    def residual(qq):
        e, frames, tip = _pose_residual(qq, F, target, w_axis, j_max)
        if collisions:
            e = ca.vertcat(e, _collision_residual(frames, tip, F, radius, active, boxes, j_max))
        return e

    e = residual(q)
    # padding joints (bounds [0, 0]) turn about the tip's z axis: without the mask a rotation residual would hand
    # them part of every step, which the bounds then undo
    Jac = ca.jacobian(e, q) @ ca.diag(ub - lb > 0)
    H = Jac.T @ Jac
    g = Jac.T @ e
    A = H + lam * (ca.diag(ca.diag(H)) + 1e-6 * ca.SX.eye(j_max))
    dq = -ca.solve(A, g)
    q_new = ca.fmin(ca.fmax(q + dq, lb), ub)
    e_new = residual(q_new)
    better = ca.dot(e_new, e_new) < ca.dot(e, e)
    q_next = ca.if_else(better, q_new, q)
    lam_next = ca.fmin(ca.fmax(ca.if_else(better, lam * 0.3, lam * 5.0), 1e-7), 1e7)
    return ca.Function(lm_step_name(j_max, n_boxes, collisions), [x],
                       [ca.vertcat(q_next, lam_next, P)])


def fk_function(j_max: int) -> ca.Function:
    """(q, F) -> (tip position, tip z axis, tip rotation): the chain's FK as a CasADi function."""
    q = ca.SX.sym("q", j_max)
    Fp = ca.SX.sym("F", 12 * (j_max + 1))
    F = [(ca.reshape(Fp[12 * i:12 * i + 9], 3, 3), Fp[12 * i + 9:12 * i + 12]) for i in range(j_max + 1)]
    _, (R, t) = forward(q, F, j_max)
    return ca.Function(f"fk_j{j_max}", [q, Fp], [t, R[:, 2], R])


def pack_fixed(fixed, j_max: int) -> np.ndarray:
    """F[0..n] (4x4 each) padded with identities to J+1 transforms, flattened in the layout above."""
    if len(fixed) - 1 > j_max:
        raise ValueError(f"chain has {len(fixed) - 1} joints, more than the function's {j_max}")
    out = np.zeros(12 * (j_max + 1))
    for i in range(j_max + 1):
        T = fixed[i] if i < len(fixed) else np.eye(4)
        out[12 * i:12 * i + 9] = T[:3, :3].reshape(-1, order="F")
        out[12 * i + 9:12 * i + 12] = T[:3, 3]
    return out


def problem_params(fixed, lower, upper, targets, j_max: int, boxes=(), n_boxes: int = 0, w_axis: float = 0.1,
                   radius=None) -> np.ndarray:
    """Parameter columns, one per target (n_params x N_T). `targets`: rows of [p, n] (position + axis) or of the
    10-wide block of `target_rows`; `boxes`: obstacles of any kind (`modsyn.obstacles`)."""
    n = len(fixed) - 1
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    if targets.shape[1] == 6:
        targets = np.hstack([targets, np.zeros((len(targets), TARGET - 6))])
    col = np.zeros(n_params(j_max, n_boxes))
    o = 12 * (j_max + 1)
    col[:o] = pack_fixed(fixed, j_max)
    o += TARGET
    col[o:o + n] = lower; o += j_max
    col[o:o + n] = upper; o += j_max
    w_col = o
    col[o] = w_axis; o += 1
    r = np.zeros(j_max + 1)
    if radius is not None:
        r[:n + 1] = radius
    col[o:o + j_max + 1] = r; o += j_max + 1
    col[o:o + n + 1] = 1.0; o += j_max + 1
    pad = np.zeros(OBSTACLE)
    pad[:3], pad[3:12], pad[12:15] = FAR, np.eye(3).reshape(-1), 1e-3
    bx = np.tile(pad, n_boxes)
    for b, box in enumerate(list(boxes)[:n_boxes]):
        bx[OBSTACLE * b:OBSTACLE * (b + 1)] = obstacle_params(box)
    col[o:o + OBSTACLE * n_boxes] = bx
    P = np.repeat(col[:, None], len(targets), axis=1)
    P[12 * (j_max + 1):12 * (j_max + 1) + TARGET] = targets.T
    full = targets[:, 9] != 0
    P[w_col, full] = targets[full, 9]  # a full-pose target weighs both its axes alike
    return P


# -- compiled and cached ---------------------------------------------------------------------------------------------
_cache: dict = {}
_lock = threading.Lock()


def cache_dir() -> Path:
    d = Path(os.environ.get("MODSYN_CACHE", Path.home() / ".cache" / "modsyn")) / f"casadi-{ca.__version__}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def compiled(f, optimize: bool | None = None, *, name: str | None = None, sources=()) -> ca.Function:
    """`f` as compiled C, cached on disk; the interpreted `f` where there is no compiler. `optimize`: -O1 (True)
    or -O0 (False); None decides by the function's size (see `_compile`).

    `f` is a Function, cached by the hash of its generated C, or a function of no arguments that builds the Function
    `name`, cached by the hash of `sources` (the files of the code that builds it) and CasADi's version: a process
    that finds the file never builds the SX graph (0.1-0.4 s a function, on every process's first search)."""
    with _lock:
        key = name or f.name()
        if key in _cache:
            return _cache[key]
        cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
        jit = cc is not None and os.environ.get("MODSYN_NO_JIT") != "1"
        so = None
        if not isinstance(f, ca.Function):
            text = b"".join(Path(p).read_bytes() for p in sources) + f"{key} {optimize} {ca.__version__}".encode()
            so = cache_dir() / f"{key}-src{hashlib.sha1(text).hexdigest()[:16]}.so"
            if jit and so.exists():
                _cache[key] = ca.external(key, str(so))
                return _cache[key]
            f = f()
        result = f
        if jit:
            try:
                result = _compile(f, cc, optimize, so)
            except (subprocess.CalledProcessError, OSError, RuntimeError) as e:
                warnings.warn(f"modsyn: compiling {key} failed ({e}); using the interpreted CasADi function")
        _cache[key] = result
        return result


def _compile(f: ca.Function, cc: str, optimize: bool | None = None, so: Path | None = None) -> ca.Function:
    """`f` compiled into `so` (default: a file named by the hash of its C), unless that file exists."""
    with tempfile.TemporaryDirectory() as tmp:
        name = f.name()
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        if so is None:
            digest = hashlib.sha1(Path(tmp, f"{name}.c").read_bytes()).hexdigest()[:16]
            so = cache_dir() / f"{name}-{digest}{'' if optimize is None else '-O' + str(int(optimize))}.so"
        if not so.exists():
            part = so.with_suffix(f".{os.getpid()}.tmp")
            # -O0 on the large collision-aware step: as fast to run as -O2 there (it is straight-line code) and
            # 10x faster to compile (1 s instead of 11 s)
            opt = "-O1" if (f.n_instructions() < 10000 if optimize is None else optimize) else "-O0"
            subprocess.run([cc, opt, "-shared", "-fPIC", "-o", str(part), str(Path(tmp, f"{name}.c")), "-lm"],
                           check=True, capture_output=True)
            os.replace(part, so)
    return ca.external(name, str(so))


def call(f: ca.Function, *inputs) -> list[np.ndarray]:
    """`f`'s outputs at dense numpy inputs, each as a (rows x columns) array, evaluated through a `FunctionBuffer`
    on the arrays' own memory. Calling `f` on arrays converts every input to a DM and every output back element by
    element, which for a batched solver's 10^4-10^5 numbers costs more than the solve itself."""
    if not all(f.sparsity_in(i).is_dense() for i in range(f.n_in())) or \
            not all(f.sparsity_out(i).is_dense() for i in range(f.n_out())):
        raise ValueError(f"{f.name()}: call takes functions of dense inputs and outputs only")
    buffer, run = f.buffer()
    kept = []  # the buffer holds pointers into these until `run` returns
    for i, x in enumerate(inputs):
        a = np.asfortranarray(x, dtype=np.float64)
        if a.size != f.nnz_in(i):
            raise ValueError(f"{f.name()}: input {i} has {a.size} numbers, the function takes {f.nnz_in(i)}")
        kept.append(a.reshape(-1, order="F"))
        buffer.set_arg(i, memoryview(kept[-1]))
    outputs = [np.empty(f.size_out(i), order="F") for i in range(f.n_out())]
    for i, o in enumerate(outputs):
        buffer.set_res(i, memoryview(o.reshape(-1, order="F")))
    run()
    return outputs


def batched_solver(j_max: int, n_boxes: int, collisions: bool, iterations: int, batch: int) -> ca.Function:
    """[Q0; lambda0; P] (J+1+n_params x batch) -> the same after `iterations` LM steps, each column on its own."""
    key = ("solver", j_max, n_boxes, collisions, iterations, batch)
    with _lock:
        if key in _cache:
            return _cache[key]
    step = compiled(lambda: lm_step(j_max, n_boxes, collisions), name=lm_step_name(j_max, n_boxes, collisions),
                    sources=(__file__,))
    fold_key = ("fold", j_max, n_boxes, collisions, iterations)
    with _lock:
        fold = _cache.setdefault(fold_key, step.fold(iterations))
    solver = fold.map(batch)
    with _lock:
        _cache[key] = solver
    return solver
