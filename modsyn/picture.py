"""Pictures of an evaluated robot in its task: a static PNG with two views, and an interactive HTML view.

Both draw one scene computed here, in Python, from the pinocchio model the evaluators use: world poses of every
collision shape, the joint frames and the tip at each target's joint solution (and along optional motion paths).
The HTML's JavaScript does no kinematics, only drawing, so neither picture can show the arm anywhere other than
where the evaluation put it.
"""
from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from .module import Shape
from .robot import Robot

# Distinct hues for targets. Grey is left out because obstacles and the base are grey.
TARGET_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf",
                 "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173")
OBSTACLE_COLOR = "#7f93ad"
BASE_COLOR = "#3c3c3c"
# Module kinds get different lightness of the target's hue, so the modules stay legible even when several arms
# overlap; the shift towards white (+) or black (-) per kind:
KIND_SHADE = {"base": -0.5, "actuator": -0.35, "link": 0.35, "bracket": 0.0, "end_effector": -0.15}
NEUTRAL_ARM = "#5a6f8c"        # the arm while animating along a path, which belongs to no single target
MAX_PATH_FRAMES = 60
PATH_STEP = 0.04               # rad of joint-space arc length per animation frame, before the cap
SORT_STEP = 0.1                # m: longest polygon side the painter's sorts see on links and obstacles


# -- geometry --------------------------------------------------------------------------------------------------------
def _revolution(profile, segments: int):
    """A convex surface of revolution about z from a (radius, z) profile running bottom to top.

    Returns vertices and polygons (vertex index lists). A profile step from or to radius zero at constant z becomes
    one flat cap polygon rather than a fan of slivers: cleaner edges in both renderers.
    """
    ang = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    verts, rings = [], []
    for r, z in profile:
        if r == 0.0:
            rings.append([len(verts)])
            verts.append((0.0, 0.0, z))
        else:
            rings.append(list(range(len(verts), len(verts) + segments)))
            verts.extend((r * c, r * s, z) for c, s in ring)
    faces = []
    for (r0, z0), (r1, z1), a, b in zip(profile, profile[1:], rings, rings[1:]):
        if len(a) == 1 and len(b) == 1:
            continue
        if len(a) == 1 and z0 == z1:
            faces.append(b[::-1])                      # bottom cap
        elif len(b) == 1 and z0 == z1:
            faces.append(a)                            # top cap
        elif len(a) == 1:
            faces.extend([a[0], b[(i + 1) % segments], b[i]] for i in range(segments))
        elif len(b) == 1:
            faces.extend([a[i], a[(i + 1) % segments], b[0]] for i in range(segments))
        else:
            faces.extend([a[i], a[(i + 1) % segments], b[(i + 1) % segments], b[i]] for i in range(segments))
    return np.array(verts), faces


def _outward_normals(V: np.ndarray, faces) -> np.ndarray:
    """Unit normals pointing away from the mesh centre (every mesh here is convex and centred on its origin), so
    winding order never matters: the HTML view culls back faces with these."""
    out = []
    for f in faces:
        P = V[f]
        n = np.zeros(3)
        for i in range(len(f)):                         # Newell's method: robust for any planar polygon
            a, b = P[i], P[(i + 1) % len(f)]
            n += np.array([(a[1] - b[1]) * (a[2] + b[2]), (a[2] - b[2]) * (a[0] + b[0]), (a[0] - b[0]) * (a[1] + b[1])])
        n /= np.linalg.norm(n) or 1.0
        if n @ P.mean(axis=0) < 0:
            n = -n
        out.append(n)
    return np.array(out)


def box_mesh(size, step: float | None = None):
    """A box centred on the origin. With `step`, each face is tiled into cells no longer than `step`: both
    renderers sort polygons by their centres, and a big face sorted as one polygon paints over things in front of
    most of it."""
    size = np.asarray(size, dtype=float)
    h = 0.5 * size
    if step is None:
        V = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return V, [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    verts, faces = [], []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        nb, nc = (max(1, math.ceil(size[k] / step - 1e-9)) for k in (b, c))
        for sign in (-1.0, 1.0):
            for i in range(nb):
                for j in range(nc):
                    faces.append(list(range(len(verts), len(verts) + 4)))
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[a], p[b], p[c] = sign * h[a], -h[b] + size[b] * (i + di) / nb, -h[c] + size[c] * (j + dj) / nc
                        verts.append(p)
    return np.array(verts), faces


def box_edges(size) -> np.ndarray:
    """The 12 edges of a box centred on the origin, as (12, 2, 3) end points."""
    h = 0.5 * np.asarray(size, dtype=float)
    C = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    return np.array([(C[i], C[j]) for i in range(8) for j in range(i + 1, 8)
                     if np.count_nonzero(C[i] != C[j]) == 1])


def shape_mesh(shape, segments: int = 20):
    """Vertices and polygons of a module collision shape in its own frame, with coal's conventions: boxes and
    cylinders centred on the origin, cylinders and capsules along z with `length` the straight part."""
    t, d = shape.type, shape.dims
    if t == "box":
        return box_mesh(d)
    lat = max(4, segments // 4)
    if t == "cylinder":
        r, h = d[0], d[1] / 2
        rings = max(1, math.ceil(2 * h / SORT_STEP))     # long links get rings, for the same reason as box tiles
        return _revolution([(0.0, -h)] + [(r, z) for z in np.linspace(-h, h, rings + 1)] + [(0.0, h)], segments)
    if t == "sphere":
        r = d[0]
        th = np.linspace(-math.pi / 2, math.pi / 2, 2 * lat + 1)
        return _revolution([(0.0 if i in (0, 2 * lat) else r * math.cos(a), r * math.sin(a))
                            for i, a in enumerate(th)], segments)
    if t == "capsule":
        r, h = d[0], d[1] / 2
        th = np.linspace(0.0, math.pi / 2, lat + 1)
        low = [(r * math.sin(a), -h - r * math.cos(a)) for a in th]
        high = [(r * math.cos(a), h + r * math.sin(a)) for a in th]
        prof = [(0.0, low[0][1])] + low[1:] + high[:-1] + [(0.0, high[-1][1])]
        return _revolution(prof, segments)
    raise ValueError(f"no mesh for shape type {t!r}")


def _transform(T: np.ndarray, V: np.ndarray) -> np.ndarray:
    return V @ T[:3, :3].T + T[:3, 3]


def _translation(xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


# -- the scene -------------------------------------------------------------------------------------------------------
def _resample_path(path, n_joints: int, index: int) -> np.ndarray:
    """Joint vectors evenly spaced in joint-space arc length, endpoints kept exactly.

    Linear interpolation between waypoints is what a sampling planner checked, so densifying a sparse path is
    faithful to it; and a long dense path is capped so the embedded animation stays a few hundred kB.
    """
    Q = np.asarray(path, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != n_joints or len(Q) == 0:
        raise ValueError(f"paths[{index}]: expected a list of joint vectors of length {n_joints}, "
                         f"got an array of shape {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise ValueError(f"paths[{index}]: joint angles must be finite")
    if len(Q) == 1 or n_joints == 0:
        return Q[:1] if len(Q) == 1 else Q[[0, -1]]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    if s[-1] == 0.0:
        return Q[[0, -1]]
    k = int(min(MAX_PATH_FRAMES, max(2, math.ceil(s[-1] / PATH_STEP) + 1)))
    t = np.linspace(0.0, s[-1], k)
    out = np.stack([np.interp(t, s, Q[:, j]) for j in range(n_joints)], axis=1)
    out[0], out[-1] = Q[0], Q[-1]
    return out


class _Posed:
    """World placements of one robot configuration, by pinocchio."""

    def __init__(self, robot: Robot, data: pin.Data, q: np.ndarray):
        model, chain = robot.model, robot.chain
        pin.framesForwardKinematics(model, data, q)
        body = [data.oMi[j].homogeneous.copy() for j in range(model.njoints)]
        self.shapes = [body[ps.body] @ ps.pose for ps in chain.shapes]
        self.joints = body[1:]
        self.tip = data.oMf[robot.tip_frame].homogeneous.copy()
        # Module input frames then the tip: a polyline through every fixed offset, so it follows the hardware
        # (actuator heights, link offsets), not just the joint origins.
        self.skeleton = [body[b] @ T for b, T in chain.module_frames] + [self.tip]


def _f(x, digits=None):
    return float(x) if digits is None else round(float(x), digits)


def _pose12(T, digits=None):
    """Row-major [R | t]: the renderer's transform needs nothing more."""
    return [_f(v, digits) for v in T[:3, :4].reshape(-1)]


def _posed_dict(p: _Posed, digits=None) -> dict:
    return {
        "shapes": [_pose12(T, digits) for T in p.shapes],
        "skeleton": [[_f(v, digits) for v in T[:3, 3]] for T in p.skeleton],
        "joints": [[_f(v, digits) for v in (*T[:3, 3], *T[:3, 2])] for T in p.joints],
        "tip": [[_f(v, digits) for v in row] for row in p.tip],
    }


def _mix(hex_color: str, amount: float) -> str:
    """Towards white (amount > 0) or black (< 0)."""
    c = np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)
    c = c + (255 - c) * amount if amount >= 0 else c * (1 + amount)
    return "#" + "".join(f"{int(round(v)):02x}" for v in np.clip(c, 0, 255))


def _axis_degrees(axis_error: float) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - float(axis_error)))))


def _check(evaluation, task):
    if len(evaluation.targets) != len(task.targets):
        raise ValueError(f"the evaluation has {len(evaluation.targets)} target results but the task has "
                         f"{len(task.targets)} targets")


def scene(evaluation, task, paths=None, title=None) -> dict:
    """Everything both pictures draw, as plain JSON-ready data (world frame, metres).

    `configs[i]` is the arm at target i's joint solution, kept at full float precision (it is what a test checks
    against FK); path frames are rounded to micrometres, far below what can be seen, to keep the HTML small.
    """
    _check(evaluation, task)
    robot = Robot(evaluation.arrangement)
    model, chain, arr = robot.model, robot.chain, evaluation.arrangement
    data = model.createData()
    n = chain.n_joints

    shapes = []
    for ps in chain.shapes:
        V, faces = shape_mesh(ps.shape)
        m = arr.modules[ps.module]
        shapes.append({"module": ps.module, "name": m.name, "kind": m.kind, "type": ps.shape.type,
                       "vertices": [[_f(v, 7) for v in row] for row in V], "faces": faces,
                       "normals": [[_f(v, 6) for v in row] for row in _outward_normals(V, faces)]})

    targets, configs = [], []
    for i, (tg, res) in enumerate(zip(task.targets, evaluation.targets)):
        q = np.asarray(res.joint_angles, dtype=float).reshape(-1)
        if q.shape != (n,):
            raise ValueError(f"target {i + 1}: {q.size} joint angles for an arm with {n} joints")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"target {i + 1}: joint angles must be finite, got {q.tolist()}")
        color = TARGET_COLORS[i % len(TARGET_COLORS)]
        targets.append({"label": f"T{i + 1}", "position": [_f(v) for v in tg.position],
                        "axis": [_f(v) for v in tg.axis], "reached": bool(res.reached),
                        "failure": res.failure or ("" if res.reached else "unreachable"),
                        "position_error": _f(res.position_error), "axis_error": _f(res.axis_error),
                        "axis_error_deg": _axis_degrees(res.axis_error), "penetration": _f(res.penetration),
                        "color": color})
        configs.append({"target": i, "q": [_f(v) for v in q], **_posed_dict(_Posed(robot, data, q))})

    path_list = []
    for k, path in enumerate(paths or []):
        Q = _resample_path(path, n, k)
        consecutive = paths is not None and len(paths) == len(task.targets) - 1
        path_list.append({"label": f"T{k + 1} \u2192 T{k + 2}" if consecutive else f"path {k + 1}",
                          "frames": [{"q": [_f(v, 9) for v in q], **_posed_dict(_Posed(robot, data, q), 6)}
                                     for q in Q]})

    # The base plate sits under the first module, square to its input z axis, like the mounting flange it is.
    first = chain.module_frames[1][1] if len(chain.module_frames) > 1 else np.eye(4)
    plate = first @ _translation((0.0, 0.0, -0.006))

    # Arrow heads count too (about 0.2 m along each tool axis), or a target at the edge loses its arrow.
    pts = [np.zeros(3)] + [tg.position for tg in task.targets] + [tg.position + 0.2 * tg.axis for tg in task.targets]
    for c in configs:
        pts += [np.array(c["tip"])[:3, 3]] + [np.array(p) for p in c["skeleton"]]
    for b in task.obstacles:
        pts += [b.center - b.size / 2, b.center + b.size / 2]
    for p in path_list:
        for fr in p["frames"]:
            pts += [np.array(v) for v in fr["skeleton"]]
    pts = np.array(pts)
    lo, hi = pts.min(axis=0) - 0.1, pts.max(axis=0) + 0.1

    ev = evaluation
    return {
        "format": "modsyn-scene-1",
        "title": title or getattr(task, "name", "") or "modsyn robot",
        "arrangement": str(arr),
        "module_set": arr.module_set.name,
        "modules": list(arr.names),
        "n_joints": n,
        "mass": _f(arr.mass),
        "cost": _f(ev.cost),
        "feasible": bool(ev.feasible),
        "n_reached": int(ev.n_reached),
        "n_targets": len(ev.targets),
        "evaluators": list(ev.evaluators),
        "shapes": shapes,
        "shape_colors": [[_mix(t["color"], KIND_SHADE.get(s["kind"], 0.0)) for s in shapes] for t in targets],
        "neutral_colors": [_mix(NEUTRAL_ARM, KIND_SHADE.get(s["kind"], 0.0)) for s in shapes],
        "targets": targets,
        "configs": configs,
        "paths": path_list,
        "obstacles": [{"center": [_f(v) for v in b.center], "size": [_f(v) for v in b.size]} for b in task.obstacles],
        "base": {"pose": _pose12(plate), "radius": 0.07, "height": 0.012},
        "bounds": [[_f(v) for v in lo], [_f(v) for v in hi]],
        "sort_step": SORT_STEP,
    }


def _summary(sc: dict) -> str:
    return (f"cost {sc['cost']:.3f} ({sc['n_joints']} joint{'s' if sc['n_joints'] != 1 else ''}, "
            f"{sc['mass']:.2f} kg)   \u00b7   {'feasible' if sc['feasible'] else 'NOT feasible'}   \u00b7   "
            f"targets reached {sc['n_reached']}/{sc['n_targets']}"
            + (f"   \u00b7   {' + '.join(sc['evaluators'])}" if sc["evaluators"] else ""))


def _target_line(t: dict) -> str:
    state = "reached" if t["reached"] else f"NOT reached ({t['failure']})"
    pen = f", penetration {1000 * t['penetration']:.1f} mm" if t["penetration"] > 0 else ""
    return (f"{t['label']} {state}, error {1000 * t['position_error']:.1f} mm / {t['axis_error_deg']:.1f}\u00b0"
            + pen)


# -- PNG -------------------------------------------------------------------------------------------------------------
def _wrap_arrangement(names, width: int) -> list[str]:
    """The arrangement string broken only between modules, each broken line ending in ">" so it reads on."""
    lines, cur = [], ""
    for k, name in enumerate(names):
        piece = name if k == 0 else f" > {name}"
        if cur and len(cur) + len(piece) > width:
            lines.append(cur + " >")
            cur = name
        else:
            cur += piece
    return lines + [cur]


def _rgb(hex_color: str) -> np.ndarray:
    return np.array([int(hex_color[i:i + 2], 16) / 255 for i in (1, 3, 5)])


def robot_png(evaluation, task, path, title=None) -> Path:
    """Write a PNG of the arm at every target's solution with the task's targets and obstacles, in an oblique
    perspective view and an orthographic top view side by side. Returns the path."""
    # Figure + the Agg canvas directly, not pyplot: no global backend switch in the caller's process, no screen.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    sc = scene(evaluation, task, title=title)
    path = Path(path)
    light = np.array([-0.35, -0.5, 0.8])
    light /= np.linalg.norm(light)

    # One polygon list for everything solid or translucent, so matplotlib's per-polygon depth sort orders arms,
    # obstacles and the base against each other; per-artist sorting would get overlapping arms wrong.
    polys, fills, edges, widths = [], [], [], []

    def add_mesh(T, V, faces, color, alpha, edge=None, edge_alpha=None, lw=0.0, normals=None):
        W = _transform(T, V)
        N = (_outward_normals(V, faces) if normals is None else normals) @ T[:3, :3].T
        base = _rgb(color)
        for f, nrm in zip(faces, N):
            shade = 0.45 + 0.55 * abs(float(nrm @ light))
            polys.append(W[f])
            fills.append((*np.clip(base * shade, 0, 1), alpha))
            e = _rgb(edge) if edge else np.clip(base * shade, 0, 1)
            edges.append((*e, alpha if edge_alpha is None else edge_alpha))
            widths.append(lw)

    obstacle_edges = []
    for b in sc["obstacles"]:
        V, faces = box_mesh(b["size"], SORT_STEP)
        add_mesh(_translation(b["center"]), V, faces, OBSTACLE_COLOR, 0.16)
        obstacle_edges.extend(box_edges(b["size"]) + np.array(b["center"]))
    base_T = np.vstack([np.array(sc["base"]["pose"]).reshape(3, 4), [0, 0, 0, 1]])
    V, faces = shape_mesh(Shape("cylinder", (sc["base"]["radius"], sc["base"]["height"])), 32)
    add_mesh(base_T, V, faces, BASE_COLOR, 1.0, lw=0.3)
    meshes = [(np.array(s["vertices"]), s["faces"], np.array(s["normals"])) for s in sc["shapes"]]
    for c, t, colors in zip(sc["configs"], sc["targets"], sc["shape_colors"]):
        for (V, faces, N), pose, col in zip(meshes, c["shapes"], colors):
            T = np.vstack([np.array(pose).reshape(3, 4), [0, 0, 0, 1]])
            add_mesh(T, V, faces, col, 1.0 if t["reached"] else 0.3, lw=0.3, normals=N)

    lo, hi = np.array(sc["bounds"][0]), np.array(sc["bounds"][1])
    mid, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    arrow = 0.14 * half

    fig = Figure(figsize=(15, 8.2), dpi=100)
    FigureCanvasAgg(fig)
    arr_lines = _wrap_arrangement(sc["modules"], 165)
    head_lines = len(arr_lines)
    n_legend = len(sc["targets"]) + (1 if sc["obstacles"] else 0) + 1
    ncol = min(n_legend, 4)
    bottom = 0.05 + 0.03 * math.ceil(n_legend / ncol)
    top = 0.87 - 0.02 * (head_lines - 1)
    # (title, elevation, azimuth, projection, left, width, zoom): matplotlib pads 3D axes generously, and an
    # orthographic plan view needs more zoom than a perspective one to fill the same space. The plan view looks from
    # 89.9 degrees, not 90: there mplot3d's view direction is parallel to its up vector and the projection overflows.
    views = [("oblique view", 24, -58, "persp", 0.0, 0.54, 1.02),
             ("top view (looking down -z)", 89.9, -90, "ortho", 0.54, 0.46, 1.3)]
    for name, elev, azim, proj, left, width, zoom in views:
        ax = fig.add_axes((left, bottom, width, top - bottom), projection="3d", computed_zorder=False)
        ax.set_proj_type(proj, **({"focal_length": 0.6} if proj == "persp" else {}))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1, 1, 1), zoom=zoom)   # equal metres along every axis: reach and clearance read true
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        if proj == "ortho":
            ax.set_zticks([])
        else:
            ax.set_zlabel("z (m)")
        ax.set_title(name, fontsize=11, pad=2)
        for pane in (ax.xaxis.pane, ax.yaxis.pane, ax.zaxis.pane):
            pane.set_facecolor((0.96, 0.96, 0.97, 1.0))
        # Obstacle outlines go under the polygons: whatever stands in front of an edge then covers it, the cheapest
        # hidden-line cue there is.
        if obstacle_edges:
            ax.add_collection3d(Line3DCollection(obstacle_edges, colors=[(0.29, 0.35, 0.44, 0.6)], linewidths=0.7,
                                                 zorder=0.8))
        ax.add_collection3d(Poly3DCollection(polys, facecolors=fills, edgecolors=edges, linewidths=widths,
                                             zorder=1))
        if proj == "persp":
            # Shadows on the floor pane and drop lines from the targets: one perspective view alone does not say
            # how far away a thing is; its footprint on the floor does.
            floor = mid[2] - half
            for c, t in zip(sc["configs"], sc["targets"]):
                S = np.array(c["skeleton"])
                ax.plot(S[:, 0], S[:, 1], np.full(len(S), floor), color=t["color"], alpha=0.3, lw=2.2, zorder=0.5,
                        solid_capstyle="round")
            for t in sc["targets"]:
                p = t["position"]
                ax.plot([p[0], p[0]], [p[1], p[1]], [p[2], floor], color=t["color"], alpha=0.55, lw=0.8,
                        ls=(0, (1, 2)), zorder=0.5)
                ax.scatter(p[0], p[1], floor, s=10, color=t["color"], alpha=0.5, depthshade=False, zorder=0.5)
        # World triad at the base: x red, y green, z blue, the ROS convention; long enough to clear the first
        # actuator, which sits on the origin.
        for axis, col in zip(np.eye(3), ("#d62728", "#2ca02c", "#1f77b4")):
            e = axis * max(0.6 * arrow, 0.12)
            ax.plot([0, e[0]], [0, e[1]], [0, e[2]], color=col, lw=2.0, zorder=3)
        # Lines and markers above the polygons: the skeleton and targets are the facts the viewer checks first.
        for c, t in zip(sc["configs"], sc["targets"]):
            S = np.array(c["skeleton"])
            style = dict(color=_mix(t["color"], -0.45), lw=1.3 if t["reached"] else 1.0,
                         ls="-" if t["reached"] else (0, (4, 2.5)), alpha=1.0 if t["reached"] else 0.75, zorder=4)
            ax.plot(S[:, 0], S[:, 1], S[:, 2], **style)
            J = np.array(c["joints"]).reshape(-1, 6)
            if len(J):
                # Each joint's axis as a short stub through its origin, the way kinematic diagrams draw them.
                stubs = np.stack([J[:, :3] - 0.25 * arrow * J[:, 3:], J[:, :3] + 0.5 * arrow * J[:, 3:]], axis=1)
                ax.add_collection3d(Line3DCollection(stubs, colors=[(0.13, 0.13, 0.13, style["alpha"])],
                                                     linewidths=0.9, zorder=4))
                ax.scatter(J[:, 0], J[:, 1], J[:, 2], s=9, color="white", edgecolors=style["color"],
                           linewidths=0.8, depthshade=False, zorder=5, alpha=style["alpha"])
            if not t["reached"]:
                tip, p = np.array(c["tip"])[:3, 3], np.array(t["position"])
                ax.plot(*np.stack([tip, p]).T, color=t["color"], lw=1.0, ls=":", zorder=4)
        for t in sc["targets"]:
            p, nv = np.array(t["position"]), np.array(t["axis"])
            ax.quiver(*p, *(nv * arrow), color=t["color"], lw=1.8, arrow_length_ratio=0.3, zorder=6)
            ax.scatter(*p, s=42, color=t["color"], edgecolors="black", linewidths=0.8, depthshade=False, zorder=7,
                       marker="o" if t["reached"] else "X")
            ax.text(*(p + np.array([0.03, 0.03, 0.04]) * half), t["label"], fontsize=9, fontweight="bold",
                    color=_mix(t["color"], -0.3), zorder=8)

    fig.suptitle(sc["title"], fontsize=14, fontweight="bold", y=0.985)
    fig.text(0.5, 0.935, "\n".join(arr_lines + [_summary(sc)]), ha="center", va="top", fontsize=10,
             family="monospace")
    handles = [Line2D([], [], color=t["color"], lw=2.2, ls="-" if t["reached"] else "--",
                      marker="o" if t["reached"] else "X", markeredgecolor="black", markersize=7,
                      label=_target_line(t)) for t in sc["targets"]]
    if sc["obstacles"]:
        handles.append(Patch(facecolor=OBSTACLE_COLOR, edgecolor="#4a5a70", alpha=0.4,
                             label=f"obstacles ({len(sc['obstacles'])} boxes)"))
    handles.append(Patch(facecolor=BASE_COLOR, label="base at origin"))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=9, frameon=False)
    fig.savefig(path, dpi=120, facecolor="white")
    return path


# -- HTML ------------------------------------------------------------------------------------------------------------
def _scene_json(sc: dict) -> str:
    # "<" escaped as \u003c (still valid JSON) so no title or name can close or confuse the <script> element.
    return json.dumps(sc, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def robot_html(evaluation, task, path, paths=None, title=None) -> Path:
    """Write a self-contained interactive 3D view (one HTML file, own JavaScript, works offline). `paths`:
    optional joint-space paths between consecutive targets, each a list of joint vectors, animated by a play
    button. Returns the path."""
    sc = scene(evaluation, task, paths=paths, title=title)
    path = Path(path)
    page = (_HTML.replace("__TITLE__", html.escape(sc["title"]))
            .replace("__SCENE__", _scene_json(sc))
            .replace("__SCRIPT__", _JS))
    path.write_text(page, encoding="utf-8")
    return path


_HTML = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__ - modsyn</title>
<style>
  html, body { margin: 0; height: 100%; overflow: hidden; background: #f4f5f7;
               font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #222; }
  #view { position: absolute; inset: 0; width: 100%; height: 100%; cursor: grab; display: block; }
  #view.drag { cursor: grabbing; }
  #panel { position: absolute; left: 12px; top: 12px; max-width: 430px; max-height: calc(100% - 24px);
           overflow: auto; background: rgba(255,255,255,0.92); border: 1px solid #d5d8de; border-radius: 8px;
           padding: 10px 12px; box-shadow: 0 2px 8px rgba(0,0,0,0.08); }
  h1 { font-size: 16px; margin: 0 0 4px; }
  .arr { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: 11.5px; color: #333; margin-bottom: 4px;
         word-break: break-word; }
  .stats { margin-bottom: 8px; }
  .bad { color: #b00020; font-weight: 600; }
  .good { color: #1b7a2c; font-weight: 600; }
  .row { display: flex; flex-wrap: wrap; gap: 4px; margin: 6px 0; align-items: center; }
  button { font: inherit; padding: 2px 9px; border: 1px solid #b9bec8; border-radius: 5px; background: #fff;
           cursor: pointer; }
  button.on { background: #2d3e57; color: #fff; border-color: #2d3e57; }
  table { border-collapse: collapse; margin-top: 4px; font-size: 12px; }
  td { padding: 1px 6px 1px 0; white-space: nowrap; }
  tr.t { cursor: pointer; }
  tr.t:hover td { background: #eef1f6; }
  .sw { display: inline-block; width: 11px; height: 11px; border-radius: 2px; vertical-align: -1px; }
  .hint { color: #666; font-size: 11.5px; margin-top: 6px; }
  #frame { width: 160px; }
  label { margin-right: 8px; user-select: none; }
</style>
</head>
<body>
<canvas id="view"></canvas>
<div id="panel">
  <h1 id="title"></h1>
  <div class="arr" id="arr"></div>
  <div class="stats" id="stats"></div>
  <div class="row" id="select"></div>
  <div class="row" id="anim" style="display:none">
    <button id="play">&#9654; play</button>
    <input type="range" id="frame" min="0" max="0" value="0">
    <span id="framelabel"></span>
  </div>
  <div class="row" id="views">view:</div>
  <div class="row">
    <label><input type="checkbox" id="cb-shapes" checked> shapes</label>
    <label><input type="checkbox" id="cb-skeleton" checked> skeleton</label>
    <label><input type="checkbox" id="cb-xray"> skeleton on top</label>
    <label><input type="checkbox" id="cb-obstacles" checked> obstacles</label>
  </div>
  <table id="targets"></table>
  <div class="hint">drag: orbit &middot; right- or shift-drag: pan &middot; wheel: zoom &middot; double-click: reset
    view &middot; keys: a = all, 1-9 = target, space = play</div>
</div>
<script type="application/json" id="modsyn-scene">__SCENE__</script>
<script>
__SCRIPT__
</script>
</body>
</html>
"""

# Hand-written canvas-2D renderer: perspective projection, painter's algorithm over polygons, segments and markers
# sorted together by depth, back faces culled on opaque solids, a headlight so the lit side is always the one seen.
_JS = r"""
"use strict";
(function () {
  const S = JSON.parse(document.getElementById("modsyn-scene").textContent);
  const cv = document.getElementById("view"), ctx = cv.getContext("2d");
  const $ = id => document.getElementById(id);

  // -- small vector kit ----------------------------------------------------------------------------------------
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = a => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; };
  const xf = (P, v) => [P[0] * v[0] + P[1] * v[1] + P[2] * v[2] + P[3],
                        P[4] * v[0] + P[5] * v[1] + P[6] * v[2] + P[7],
                        P[8] * v[0] + P[9] * v[1] + P[10] * v[2] + P[11]];
  const rot = (P, v) => [P[0] * v[0] + P[1] * v[1] + P[2] * v[2],
                         P[4] * v[0] + P[5] * v[1] + P[6] * v[2],
                         P[8] * v[0] + P[9] * v[1] + P[10] * v[2]];
  const rgb = h => [parseInt(h.slice(1, 3), 16), parseInt(h.slice(3, 5), 16), parseInt(h.slice(5, 7), 16)];
  const rgba = (c, k, a) => `rgba(${Math.min(255, c[0] * k) | 0},${Math.min(255, c[1] * k) | 0},` +
                            `${Math.min(255, c[2] * k) | 0},${a})`;
  const translate = (t) => [1, 0, 0, t[0], 0, 1, 0, t[1], 0, 0, 1, t[2]];

  // Local meshes built in Python; a box mesh for obstacles and a cylinder for the base plate made here.
  // Obstacle faces are tiled (cells of at most STEP) and their edges cut likewise: the painter's sort goes by
  // centres, and one big translucent face sorted as a whole would tint an arm passing in front of it.
  const STEP = S.sort_step;
  function boxMesh(s) {
    const h = mul(s, 0.5), V = [], F = [], N = [];
    for (let a = 0; a < 3; a++) {
      const b = (a + 1) % 3, c = (a + 2) % 3;
      const nb = Math.max(1, Math.ceil(s[b] / STEP - 1e-9)), nc = Math.max(1, Math.ceil(s[c] / STEP - 1e-9));
      for (const sign of [-1, 1])
        for (let i = 0; i < nb; i++) for (let j = 0; j < nc; j++) {
          const f = [];
          for (const [di, dj] of [[0, 0], [1, 0], [1, 1], [0, 1]]) {
            const p = [0, 0, 0];
            p[a] = sign * h[a]; p[b] = -h[b] + s[b] * (i + di) / nb; p[c] = -h[c] + s[c] * (j + dj) / nc;
            f.push(V.length); V.push(p);
          }
          const n = [0, 0, 0]; n[a] = sign;
          F.push(f); N.push(n);
        }
    }
    const E = [], C = [];
    for (const x of [-1, 1]) for (const y of [-1, 1]) for (const z of [-1, 1]) C.push([x * h[0], y * h[1], z * h[2]]);
    for (let i = 0; i < 8; i++) for (let j = i + 1; j < 8; j++) {
      const d = sub(C[j], C[i]);
      if ((d[0] !== 0) + (d[1] !== 0) + (d[2] !== 0) !== 1) continue;
      const n = Math.max(1, Math.ceil(Math.hypot(d[0], d[1], d[2]) / STEP - 1e-9));
      for (let k = 0; k < n; k++) E.push([add(C[i], mul(d, k / n)), add(C[i], mul(d, (k + 1) / n))]);
    }
    return {vertices: V, faces: F, normals: N, edges: E};
  }
  function cylMesh(r, len, seg) {
    const V = [], F = [], N = [], top = [], bot = [];
    for (let i = 0; i < seg; i++) {
      const a = 2 * Math.PI * i / seg;
      V.push([r * Math.cos(a), r * Math.sin(a), -len / 2], [r * Math.cos(a), r * Math.sin(a), len / 2]);
    }
    for (let i = 0; i < seg; i++) {
      const j = (i + 1) % seg, a = 2 * Math.PI * (i + 0.5) / seg;
      F.push([2 * i, 2 * j, 2 * j + 1, 2 * i + 1]); N.push([Math.cos(a), Math.sin(a), 0]);
      bot.push(2 * (seg - 1 - i)); top.push(2 * i + 1);
    }
    F.push(bot, top); N.push([0, 0, -1], [0, 0, 1]);
    return {vertices: V, faces: F, normals: N};
  }
  const baseMesh = cylMesh(S.base.radius, S.base.height, 32);
  const targetRGB = S.targets.map(t => rgb(t.color));
  const shapeRGB = S.shape_colors.map(cs => cs.map(rgb));
  const neutralRGB = S.neutral_colors.map(rgb);
  const obstacleMeshes = S.obstacles.map(o => ({mesh: boxMesh(o.size), pose: translate(o.center)}));

  // -- camera --------------------------------------------------------------------------------------------------
  const lo = S.bounds[0], hi = S.bounds[1];
  const mid = mul(add(lo, hi), 0.5), radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  const FOV = 40 * Math.PI / 180;
  const cam = {};
  const deg = Math.PI / 180, PITCH_MAX = Math.PI / 2 - 1e-3;   // short of the pole, where "up" is undefined
  // Named views (yaw, pitch): the first is the PNG's oblique view (azimuth -58, elevation 24), so both pictures
  // start alike; "top" puts x right and y up, "front" looks along +y, "side" along -x.
  const VIEWS = {oblique: [-58, 24], top: [-90, 90], front: [-90, 0], side: [0, 0]};
  function resetView(name) {
    const v = VIEWS[name || "oblique"];
    cam.yaw = v[0] * deg; cam.pitch = Math.max(-PITCH_MAX, Math.min(PITCH_MAX, v[1] * deg));
    cam.center = mid.slice();
    cam.dist = 0.8 * radius / Math.sin(FOV / 2);
  }
  resetView();
  let W = 0, H = 0, CX = 0, B = null, focal = 1;
  function basis() {
    const cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
    const back = [cp * Math.cos(cam.yaw), cp * Math.sin(cam.yaw), sp];
    const f = mul(back, -1), r = unit(cross(f, [0, 0, 1])), u = cross(r, f);
    const eye = add(cam.center, mul(back, cam.dist));
    // Headlight from above-left of the viewer: the faces turned to the camera are always the lit ones.
    const light = unit(add(add(mul(f, -1), mul(u, 0.7)), mul(r, -0.45)));
    return {eye, f, r, u, light};
  }
  function project(p) {
    const d = sub(p, B.eye), z = dot(d, B.f);
    return [CX + focal * dot(d, B.r) / z, H / 2 - focal * dot(d, B.u) / z, z];
  }
  const NEAR = 0.02;

  // -- drawable items ------------------------------------------------------------------------------------------
  let items = [];
  function poly(world, normal, color, alpha, opts) {
    opts = opts || {};
    let c = [0, 0, 0];
    for (const p of world) c = add(c, p);
    c = mul(c, 1 / world.length);
    const toEye = sub(B.eye, c);
    if (!opts.twoSided && dot(normal, toEye) <= 0) return;          // back face of a closed solid
    const pts = world.map(project);
    let depth = 0;
    for (const p of pts) { if (p[2] < NEAR) return; depth += p[2]; }
    const k = 0.42 + 0.58 * Math.abs(dot(normal, B.light));
    items.push({t: 0, pts, depth: depth / pts.length + (opts.bias || 0), fill: rgba(color, k, alpha),
                stroke: opts.stroke || rgba(color, k, Math.min(1, alpha + 0.05)), lw: opts.lw || 0.6});
  }
  function mesh(m, P, color, alpha, opts) {
    const V = m.vertices.map(v => xf(P, v));
    m.faces.forEach((f, i) => poly(f.map(j => V[j]), rot(P, m.normals[i]), color, alpha, opts));
  }
  function seg(a, b, color, lw, opts) {
    opts = opts || {};
    // Long segments are cut into pieces for the same reason faces are tiled; dashed ones are not, since each
    // piece would restart its dash pattern.
    const d = sub(b, a), n = opts.dash || opts.top ? 1 : Math.max(1, Math.ceil(Math.hypot(...d) / STEP));
    for (let k = 0; k < n; k++) {
      const pa = project(add(a, mul(d, k / n))), pb = project(add(a, mul(d, (k + 1) / n)));
      if (pa[2] < NEAR || pb[2] < NEAR) continue;
      items.push({t: 1, a: pa, b: pb, depth: opts.top ? -1e9 : 0.5 * (pa[2] + pb[2]) - 0.002, color, lw,
                  dash: opts.dash || null});
    }
  }
  function dotMark(p, color, r, opts) {
    opts = opts || {};
    const q = project(p);
    if (q[2] < NEAR) return;
    items.push({t: 2, p: q, depth: opts.top ? -1e9 : q[2] - 0.02, color, r, edge: opts.edge || "#000",
                shape: opts.shape || "o", label: opts.label || null, labelColor: opts.labelColor});
  }
  function arrow(p, n, len, color) {
    const e = add(p, mul(n, len));
    seg(p, e, color, 2.4);
    const pe = project(e), pb = project(add(p, mul(n, 0.72 * len)));
    if (pe[2] < NEAR || pb[2] < NEAR) return;
    // The head is drawn in screen space, pointing along the projected axis: always readable, never edge-on.
    let dx = pe[0] - pb[0], dy = pe[1] - pb[1];
    const l = Math.hypot(dx, dy);
    if (l < 1e-6) return;
    dx /= l; dy /= l;
    const s = Math.max(6, Math.min(14, l));
    items.push({t: 3, pts: [[pe[0], pe[1]], [pe[0] - s * dx + 0.5 * s * dy, pe[1] - s * dy - 0.5 * s * dx],
                            [pe[0] - s * dx - 0.5 * s * dy, pe[1] - s * dy + 0.5 * s * dx]],
                depth: pe[2] - 0.01, fill: color});
  }

  // -- state ---------------------------------------------------------------------------------------------------
  const frames = [];     // every animation frame over all paths, in order
  S.paths.forEach((p, k) => p.frames.forEach((fr, i) => frames.push({path: k, i, n: p.frames.length, fr})));
  let selected = "all";  // "all" | target index | "anim"
  let frameIndex = 0, playing = false, lastT = 0;
  const show = {shapes: true, skeleton: true, xray: false, obstacles: true};

  function darker(c, k) { return `rgb(${c[0] * k | 0},${c[1] * k | 0},${c[2] * k | 0})`; }

  function drawArm(posed, colors, accent, faded) {
    const alpha = faded ? 0.3 : 1.0;
    if (show.shapes)
      S.shapes.forEach((s, i) => mesh(s, posed.shapes[i], colors[i], alpha, {}));
    if (show.skeleton) {
      const col = darker(accent, 0.55), top = show.xray || !show.shapes;
      for (let i = 0; i + 1 < posed.skeleton.length; i++)
        seg(posed.skeleton[i], posed.skeleton[i + 1], col, faded ? 1.3 : 2.0, {dash: faded ? [6, 4] : null, top});
      const ax = 0.06 * radius;
      for (const j of posed.joints) {
        const o = j.slice(0, 3), z = j.slice(3, 6);
        seg(sub(o, mul(z, 0.5 * ax)), add(o, mul(z, ax)), "#222", 1.3, {top});   // joint axis through its origin
        dotMark(o, "#fff", 3.2, {edge: col, top});
      }
    }
  }

  function build() {
    items = [];
    B = basis();
    // Floor grid under the scene, drawn first and unsorted: it is a backdrop, not an object.
    const z0 = lo[2], step = radius > 1.5 ? 0.5 : 0.25;
    const gx0 = Math.floor(lo[0] / step) * step, gx1 = Math.ceil(hi[0] / step) * step;
    const gy0 = Math.floor(lo[1] / step) * step, gy1 = Math.ceil(hi[1] / step) * step;
    const grid = [];
    for (let x = gx0; x <= gx1 + 1e-9; x += step) grid.push([[x, gy0, z0], [x, gy1, z0]]);
    for (let y = gy0; y <= gy1 + 1e-9; y += step) grid.push([[gx0, y, z0], [gx1, y, z0]]);
    const under = items; items = [];
    for (const [a, b] of grid) seg(a, b, "rgba(120,125,135,0.35)", 1);
    const floor = items; items = under;

    if (show.obstacles)
      for (const o of obstacleMeshes) {
        mesh(o.mesh, o.pose, rgb("#7f93ad"), 0.2, {twoSided: true, stroke: "none"});
        for (const [a, b] of o.mesh.edges) seg(xf(o.pose, a), xf(o.pose, b), "rgba(60,75,95,0.6)", 1);
      }
    mesh(baseMesh, S.base.pose, rgb("#3c3c3c"), 1.0, {});
    const L = Math.max(0.09 * radius, 0.12);   // world triad, clear of the first actuator on the origin
    seg([0, 0, 0], [L, 0, 0], "#d62728", 2.5); seg([0, 0, 0], [0, L, 0], "#2ca02c", 2.5);
    seg([0, 0, 0], [0, 0, L], "#1f77b4", 2.5);

    if (selected === "anim" && frames.length) {
      drawArm(frames[frameIndex].fr, neutralRGB, rgb("#5a6f8c"), false);
    } else {
      S.configs.forEach((c, i) => {
        if (selected !== "all" && selected !== i) return;
        const t = S.targets[i];
        drawArm(c, shapeRGB[i], targetRGB[i], !t.reached);
        if (!t.reached) seg([c.tip[0][3], c.tip[1][3], c.tip[2][3]], t.position, t.color, 1.5, {dash: [2, 4]});
      });
    }
    const aLen = 0.13 * radius;
    S.targets.forEach((t, i) => {
      const dim = selected !== "all" && selected !== "anim" && selected !== i;
      const col = dim ? "rgba(150,150,150,0.8)" : t.color;
      arrow(t.position, t.axis, aLen, col);
      // Targets on top of everything: the tool ends on its target and would otherwise hide the marker it meets.
      dotMark(t.position, col, 5.5, {shape: t.reached ? "o" : "x", label: t.label, top: true,
                                      labelColor: dim ? "#999" : darker(targetRGB[i], 0.7)});
    });
    return floor;
  }

  function render() {
    const dpr = window.devicePixelRatio || 1;
    const w = cv.clientWidth, h = cv.clientHeight;
    if (cv.width !== Math.round(w * dpr) || cv.height !== Math.round(h * dpr)) {
      cv.width = Math.round(w * dpr); cv.height = Math.round(h * dpr);
    }
    // On a wide window the scene is centred in the space right of the panel, which would otherwise hide part of it.
    const pr = $("panel").getBoundingClientRect().right;
    const free = w - pr > 0.4 * w ? w - pr : w;
    W = w; H = h; CX = w - free / 2; focal = 0.5 * Math.min(free, h) / Math.tan(FOV / 2);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const floor = build();
    ctx.lineJoin = "round"; ctx.lineCap = "round";
    for (const s of floor) line(s);
    items.sort((a, b) => b.depth - a.depth);              // far to near
    for (const it of items) {
      if (it.t === 0) {
        ctx.beginPath();
        ctx.moveTo(it.pts[0][0], it.pts[0][1]);
        for (let i = 1; i < it.pts.length; i++) ctx.lineTo(it.pts[i][0], it.pts[i][1]);
        ctx.closePath();
        ctx.fillStyle = it.fill; ctx.fill();
        if (it.stroke !== "none") { ctx.strokeStyle = it.stroke; ctx.lineWidth = it.lw; ctx.stroke(); }
      } else if (it.t === 1) {
        line(it);
      } else if (it.t === 2) {
        ctx.lineWidth = 1.4; ctx.strokeStyle = it.edge; ctx.fillStyle = it.color;
        const [x, y] = it.p, r = it.r;
        ctx.beginPath();
        if (it.shape === "x") {
          ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r); ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r);
          ctx.strokeStyle = it.color; ctx.lineWidth = 3; ctx.stroke();
        } else {
          ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
        }
        if (it.label) {
          // A white halo keeps the label legible over a module of its own colour.
          ctx.font = "bold 12px system-ui, sans-serif"; ctx.fillStyle = it.labelColor || "#222";
          ctx.strokeStyle = "rgba(255,255,255,0.9)"; ctx.lineWidth = 3;
          ctx.strokeText(it.label, x + r + 3, y - r - 2); ctx.fillText(it.label, x + r + 3, y - r - 2);
        }
      } else {
        ctx.beginPath(); ctx.moveTo(it.pts[0][0], it.pts[0][1]);
        ctx.lineTo(it.pts[1][0], it.pts[1][1]); ctx.lineTo(it.pts[2][0], it.pts[2][1]); ctx.closePath();
        ctx.fillStyle = it.fill; ctx.fill();
      }
    }
  }
  function line(s) {
    ctx.beginPath(); ctx.moveTo(s.a[0], s.a[1]); ctx.lineTo(s.b[0], s.b[1]);
    ctx.strokeStyle = s.color; ctx.lineWidth = s.lw; ctx.setLineDash(s.dash || []); ctx.stroke(); ctx.setLineDash([]);
  }
  let pending = false;
  function redraw() { if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; render(); }); } }

  // -- panel ---------------------------------------------------------------------------------------------------
  $("title").textContent = S.title;
  $("arr").textContent = S.arrangement;
  const st = $("stats");
  const span = (text, cls) => {
    const e = document.createElement("span");
    e.textContent = text;
    if (cls) e.className = cls;
    return e;
  };
  st.append(span(`cost ${S.cost.toFixed(3)} (${S.n_joints} joint${S.n_joints === 1 ? "" : "s"}, ` +
                 `${S.mass.toFixed(2)} kg) \u00b7 `),
            span(S.feasible ? "feasible" : "not feasible", S.feasible ? "good" : "bad"),
            span(` \u00b7 targets reached ${S.n_reached}/${S.n_targets}` +
                 (S.evaluators.length ? ` \u00b7 ${S.evaluators.join(" + ")}` : "")));
  const buttons = [];
  function button(text, value, color) {
    const b = document.createElement("button");
    b.textContent = text;
    if (color) b.style.borderLeft = `5px solid ${color}`;
    b.onclick = () => select(value);
    $("select").append(b);
    buttons.push([b, value]);
  }
  button("all", "all");
  S.targets.forEach((t, i) => button(t.label, i, t.color));
  function select(v) {
    selected = v;
    if (v !== "anim") stop();
    for (const [b, val] of buttons) b.classList.toggle("on", val === v);
    redraw();
  }
  const table = $("targets");
  S.targets.forEach((t, i) => {
    const tr = document.createElement("tr");
    tr.className = "t";
    tr.onclick = () => select(i);
    const cells = [null, t.label, t.reached ? "reached" : `not reached: ${t.failure}`,
                   `${(1000 * t.position_error).toFixed(1)} mm`, `${t.axis_error_deg.toFixed(1)}\u00b0`,
                   t.penetration > 0 ? `pen. ${(1000 * t.penetration).toFixed(1)} mm` : ""];
    cells.forEach((c, k) => {
      const td = document.createElement("td");
      if (k === 0) { const sw = span(""); sw.className = "sw"; sw.style.background = t.color; td.append(sw); }
      else td.textContent = c;
      if (k === 2) td.className = t.reached ? "good" : "bad";
      tr.append(td);
    });
    table.append(tr);
  });
  for (const name of Object.keys(VIEWS)) {
    const b = document.createElement("button");
    b.textContent = name;
    b.onclick = () => { resetView(name); redraw(); };
    $("views").append(b);
  }
  for (const key of ["shapes", "skeleton", "xray", "obstacles"])
    $("cb-" + key).onchange = e => { show[key] = e.target.checked; redraw(); };

  // -- animation -----------------------------------------------------------------------------------------------
  const slider = $("frame");
  function showFrame(k) {
    frameIndex = Math.max(0, Math.min(frames.length - 1, k));
    slider.value = frameIndex;
    const f = frames[frameIndex];
    $("framelabel").textContent = `${S.paths[f.path].label}  ${f.i + 1}/${f.n}`;
    redraw();
  }
  function stop() { playing = false; $("play").innerHTML = "&#9654; play"; }
  function tick(t) {
    if (!playing) return;
    if (t - lastT > 1000 / 30) {                // 30 frames/s: a path of 60 frames takes two seconds
      lastT = t;
      if (frameIndex + 1 >= frames.length) { stop(); return; }
      showFrame(frameIndex + 1);
    }
    requestAnimationFrame(tick);
  }
  function play() {
    if (!frames.length) return;
    if (playing) { stop(); return; }
    if (selected !== "anim") select("anim");
    if (frameIndex + 1 >= frames.length) frameIndex = 0;
    playing = true; $("play").innerHTML = "&#10073;&#10073; pause";
    showFrame(frameIndex);
    requestAnimationFrame(tick);
  }
  if (frames.length) {
    $("anim").style.display = "";
    slider.max = frames.length - 1;
    slider.oninput = () => { stop(); if (selected !== "anim") select("anim"); showFrame(+slider.value); };
    $("play").onclick = play;
    showFrame(0);
  }

  // -- mouse -----------------------------------------------------------------------------------------------------
  let drag = null;
  cv.addEventListener("contextmenu", e => e.preventDefault());
  cv.addEventListener("pointerdown", e => {
    drag = {x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey};
    cv.setPointerCapture(e.pointerId); cv.classList.add("drag");
  });
  cv.addEventListener("pointermove", e => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      const s = cam.dist / focal, b = basis();
      cam.center = add(cam.center, add(mul(b.r, -dx * s), mul(b.u, dy * s)));
    } else {
      cam.yaw -= dx * 0.008;
      cam.pitch = Math.max(-PITCH_MAX, Math.min(PITCH_MAX, cam.pitch + dy * 0.008));
    }
    redraw();
  });
  const release = e => { drag = null; cv.classList.remove("drag"); };
  cv.addEventListener("pointerup", release);
  cv.addEventListener("pointercancel", release);
  cv.addEventListener("wheel", e => {
    e.preventDefault();
    const d = Math.max(0.05 * radius, Math.min(20 * radius, cam.dist * Math.exp(e.deltaY * 0.0012)));
    // Zoom about the point under the cursor (in the plane through the orbit centre), as CAD viewers do.
    const rect = cv.getBoundingClientRect(), b = basis(), s = cam.dist / focal;
    const off = add(mul(b.r, (e.clientX - rect.left - CX) * s), mul(b.u, -(e.clientY - rect.top - H / 2) * s));
    cam.center = add(cam.center, mul(off, 1 - d / cam.dist));
    cam.dist = d;
    redraw();
  }, {passive: false});
  cv.addEventListener("dblclick", () => { resetView(); redraw(); });
  window.addEventListener("keydown", e => {
    if (e.target.tagName === "INPUT") return;
    if (e.key === "a") select("all");
    else if (e.key >= "1" && e.key <= "9" && +e.key <= S.targets.length) select(+e.key - 1);
    else if (e.key === " " && frames.length) { e.preventDefault(); play(); }
  });
  window.addEventListener("resize", redraw);
  // A URL fragment picks the starting state, e.g. robot.html#T2, #frame=30 or #all&view=top: links that open on
  // the configuration under discussion, and headless screenshots of any of them (also &zoom=2&center=x,y,z).
  select("all");
  for (const part of location.hash.slice(1).split("&")) {
    const [k, v] = part.split("=");
    const m = /^T(\d+)$/.exec(k);
    if (m && +m[1] >= 1 && +m[1] <= S.targets.length) select(+m[1] - 1);
    else if (k === "frame" && frames.length) { select("anim"); showFrame(+v || 0); }
    else if (k === "view" && VIEWS[v]) resetView(v);
    else if (k === "zoom" && +v > 0) cam.dist /= +v;
    else if (k === "center" && v && v.split(",").length === 3) cam.center = v.split(",").map(Number);
  }
})();
"""
