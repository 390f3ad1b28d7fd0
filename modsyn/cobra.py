"""CoBRA task files (the JSON of Timor Python's Task) to modsyn tasks, and back.

What is kept, and how (every translation is conservative: a robot modsyn calls feasible fulfils the CoBRA goal):
- goals `reach` and `at` become targets (a static design cannot tell them apart: both must hold at one pose). The
  tolerance of a goal is the largest modsyn tolerance inside the CoBRA region: position projections x, y, z (a ball
  inside the box; the interval must contain the nominal value on both sides), r_sph and r_cyl ([0, r]: a ball of
  radius r); rotation projections Theta_R ([0, a]: the geodesic angle a) and N_x, N_y, N_z (a component of the
  axis-angle error vector is at most its norm, the angle: [lo, hi] around 0 gives min(-lo, hi)). theta, phi_sph and
  phi_cyl are kept only when they span their whole range (they bound the direction of the position error, which a
  ball cannot). Frames (`toleranceFrame`) do not change a ball or an angle bound. modsyn's tolerances are per task:
  the strictest goal's apply to all, and that is stated. A goal whose rotation is free (no rotation projection, or
  Theta_R reaching pi) becomes a position + axis target with axis tolerance 2 - 1e-9 (every axis but the opposite).
- obstacles: box {x, y, z}, cylinder {r, z}, sphere {r}, each at its 4x4 `pose` in the world; a mesh {file, scale}
  whose file exists (relative to the task file) is loaded through coal and becomes its bounding box in its own frame,
  which contains it (stated); a mesh whose file is absent is refused by name.
- constraints: `joint` q (joint limits: always checked), tau (switches the torque check on: `checks: [torque]`), dq
  and ddq (hold at the static poses modsyn designs for: stated, not checked); selfCollisionFree, collisionFree,
  allGoalsFulfilled, goalsBySameRobot (always so in modsyn); allGoalsFulfilledInOrder (the targets are put in that
  order, which the motion evaluator follows); a fixed `basePlacement` is the task's base pose.
Refused, by name: goals of other types (follow, pause, returnTo, ...), a free base placement (one with a tolerance),
`endEffector` and unknown constraints, intervals that do not contain the nominal pose, other gravity than
(0, 0, -9.81) with a torque constraint. A refusal lists every problem of the file, each naming its goal, obstacle or
constraint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import load_data_file
from .rotations import rotation_about, rotation_problem
from .task import Task, TaskError

FREE_AXIS = 2.0 - 1e-9          # 1 - cos(angle) below 2: every tool axis but the exactly opposite one
GRAVITY = (0.0, 0.0, -9.81)
KEPT_CONSTRAINTS = {"selfCollisionFree", "collisionFree", "allGoalsFulfilled", "goalsBySameRobot"}
POSITION = {"x", "y", "z", "r_sph", "r_cyl"}
ROTATION = {"Theta_R", "N_x", "N_y", "N_z"}
DIRECTION = {"theta": (0.0, math.pi), "phi_sph": (-math.pi, math.pi), "phi_cyl": (-math.pi, math.pi)}


class CobraError(ValueError):
    pass


@dataclass(frozen=True)
class CobraImport:
    task: Task
    notes: tuple[str, ...]   # each translation that is not one to one, stated


def _pose(value, where: str, problems: list) -> np.ndarray | None:
    try:
        T = np.array(value, dtype=float)
    except (TypeError, ValueError):
        T = None
    if T is None or T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        problems.append(f"{where}: expected a 4x4 homogeneous matrix")
        return None
    bad = rotation_problem(T[:3, :3])
    if bad:
        problems.append(f"{where}: rotation {bad}")
        return None
    return T


def _interval(value, where: str, problems: list):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        problems.append(f"{where}: expected an interval [lo, hi]")
        return None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        problems.append(f"{where}: expected finite lo <= hi, got {list(value)}")
        return None
    return lo, hi


def _goal_tolerance(pose: dict, where: str, problems: list):
    """(eps_p, eps_r or None for a free rotation) of one goal pose."""
    names = pose.get("toleranceProjection", [])
    values = pose.get("tolerance", [])
    if not isinstance(names, list) or not isinstance(values, list) or len(names) != len(values):
        problems.append(f"{where}: toleranceProjection and tolerance must be lists of the same length")
        return None
    if not names:
        problems.append(f"{where}: no toleranceProjection (modsyn needs a position tolerance)")
        return None
    eps_p, eps_r = math.inf, math.inf
    for k, (name, value) in enumerate(zip(names, values)):
        w = f"{where}: projection {name} ({k})"
        iv = _interval(value, w, problems)
        if iv is None:
            continue
        lo, hi = iv
        if name in ("r_sph", "r_cyl", "Theta_R"):
            if lo > 0 or hi <= 0:
                problems.append(f"{w}: [{lo:g}, {hi:g}] excludes the nominal pose; modsyn's tolerances are centred "
                                "on it")
            elif name == "Theta_R":
                eps_r = min(eps_r, hi)
            else:
                eps_p = min(eps_p, hi)
        elif name in ("x", "y", "z", "N_x", "N_y", "N_z"):
            if not lo < 0 < hi:
                problems.append(f"{w}: [{lo:g}, {hi:g}] does not hold the nominal value inside; modsyn's tolerances "
                                "are centred on it")
            elif name in POSITION:
                eps_p = min(eps_p, -lo, hi)
            else:
                eps_r = min(eps_r, -lo, hi)
        elif name in DIRECTION:
            full = DIRECTION[name]
            if lo > full[0] + 1e-9 or hi < full[1] - 1e-9:
                problems.append(f"{w}: [{lo:g}, {hi:g}] bounds the direction of the position error, which modsyn's "
                                "ball tolerance cannot keep")
        else:
            problems.append(f"{w}: unknown tolerance projection {name!r}")
    if not math.isfinite(eps_p):
        problems.append(f"{where}: the position is free (no x, y, z, r_sph or r_cyl projection); modsyn targets "
                        "always have a position tolerance")
        return None
    return eps_p, (eps_r if eps_r < math.pi else None)


def _geometry(g, where: str, base_dir: Path | None, problems: list, notes: list):
    """(kind, dict for the modsyn task file) of one CoBRA collision geometry."""
    if not isinstance(g, dict):
        problems.append(f"{where}: expected a geometry object")
        return None
    kind, p = g.get("type"), g.get("parameters", {})
    T = _pose(g.get("pose", np.eye(4).tolist()), f"{where} pose", problems)
    if T is None:
        return None
    c, R = [float(v) for v in T[:3, 3]], T[:3, :3]
    try:
        if kind == "box":
            return "boxes", {"center": c, "size": [float(p["x"]), float(p["y"]), float(p["z"])],
                             "orientation": R.tolist()}
        if kind == "sphere":
            return "spheres", {"center": c, "radius": float(p["r"])}
        if kind == "cylinder":
            return "cylinders", {"center": c, "radius": float(p["r"]), "length": float(p["z"]),
                                 "axis": [float(v) for v in R[:, 2]]}
    except (KeyError, TypeError, ValueError):
        problems.append(f"{where}: {kind} parameters {p!r} incomplete")
        return None
    if kind == "mesh":
        f = p.get("file", "") if isinstance(p, dict) else ""
        path = (base_dir / f) if base_dir is not None else Path(f)
        if not f or not path.is_file():
            problems.append(f"{where}: collision mesh {f or '(no file)'} not found"
                            + (f" (looked for {path})" if f else ""))
            return None
        box = _mesh_box(path, p.get("scale", 1.0), T, where, problems)
        if box is not None:
            notes.append(f"{where}: collision mesh {f} became its bounding box {[round(s, 4) for s in box['size']]} m "
                         "in its own frame (loaded through coal), which contains it")
            return "boxes", box
        return None
    problems.append(f"{where}: geometry type {kind!r} is not supported (box, cylinder, sphere, mesh)")
    return None


def _mesh_box(path: Path, scale, T, where, problems):
    import coal
    s = np.broadcast_to(np.asarray(scale, dtype=float), (3,)).copy()
    try:
        mesh = coal.MeshLoader().load(str(path), s)
    except (ValueError, RuntimeError) as e:
        problems.append(f"{where}: collision mesh {path.name} cannot be read ({str(e).splitlines()[-1]})")
        return None
    V = np.asarray(mesh.vertices())
    lo, hi = V.min(axis=0), V.max(axis=0)
    centre = T[:3, :3] @ ((lo + hi) / 2) + T[:3, 3]
    return {"center": [float(v) for v in centre], "size": [float(v) for v in hi - lo],
            "orientation": T[:3, :3].tolist()}


def cobra_task(data, source: str | Path | None = None) -> CobraImport:
    """The modsyn task of a CoBRA task (its parsed JSON); `source` names the file and holds its mesh assets."""
    label = str(source) if source is not None else "(CoBRA task)"
    base_dir = Path(source).parent if source is not None else None
    problems, notes = [], []
    if not isinstance(data, dict):
        raise CobraError(f"{label}: expected a CoBRA task object (header, obstacles, constraints, goals)")
    header = data.get("header", {}) if isinstance(data.get("header", {}), dict) else {}
    name = str(header.get("taskName") or header.get("ID") or (Path(source).stem if source else "cobra-task"))

    checks, order, base = [], None, None
    for k, c in enumerate(data.get("constraints", []) or []):
        ctype = c.get("type") if isinstance(c, dict) else None
        where = f"constraints[{k}] ({ctype})"
        if ctype == "joint":
            parts = c.get("parts", [])
            unknown = sorted(set(parts) - {"q", "dq", "ddq", "tau"})
            if unknown:
                problems.append(f"{where}: unknown part(s) {', '.join(map(str, unknown))}")
            if "tau" in parts:
                checks.append("torque")
                gravity = header.get("gravity", list(GRAVITY))
                if not np.allclose(np.asarray(gravity, dtype=float), GRAVITY):
                    problems.append(f"{where}: tau under gravity {gravity}; modsyn's torque check uses "
                                    f"{list(GRAVITY)}")
            if {"dq", "ddq"} & set(parts):
                notes.append(f"{where}: {', '.join(sorted({'dq', 'ddq'} & set(parts)))} hold at the static poses "
                             "modsyn designs for (not checked)")
        elif ctype in KEPT_CONSTRAINTS:
            continue
        elif ctype == "allGoalsFulfilledInOrder":
            order = [str(i) for i in c.get("order", [])]
        elif ctype == "basePlacement":
            pose = c.get("pose", {}) if isinstance(c.get("pose", {}), dict) else {}
            tol = [_interval(v, f"{where}: tolerance", problems) for v in pose.get("tolerance", []) or []]
            if pose.get("toleranceProjection") and any(iv is not None and iv != (0.0, 0.0) for iv in tol):
                problems.append(f"{where}: a free base placement (toleranceProjection "
                                f"{pose.get('toleranceProjection')}) is not supported; modsyn's base pose is fixed")
            else:
                base = _pose(pose.get("nominal"), f"{where}: nominal", problems)
        else:
            problems.append(f"{where}: constraint type {ctype!r} is not supported")
    if base is None and not any("basePlacement" in p for p in problems):
        notes.append("no basePlacement: the base stands at the origin")

    targets, tolerances, ids = [], [], []
    for k, g in enumerate(data.get("goals", []) or []):
        gtype = g.get("type") if isinstance(g, dict) else None
        gid = g.get("ID", k) if isinstance(g, dict) else k
        where = f"goals[{k}] (ID {gid}, {gtype})"
        if gtype not in ("reach", "at"):
            problems.append(f"{where}: goal type {gtype!r} is not supported (reach and at are)")
            continue
        pose = g.get("goalPose")
        if not isinstance(pose, dict):
            problems.append(f"{where}: no goalPose")
            continue
        T = _pose(pose.get("nominal"), f"{where}: goalPose.nominal", problems)
        tol = _goal_tolerance(pose, f"{where}: goalPose", problems)
        if T is None or tol is None:
            continue
        ids.append(str(gid))
        tolerances.append(tol)
        p = [float(v) for v in T[:3, 3]]
        if tol[1] is None:
            targets.append({"position": p, "axis": [float(v) for v in T[:3, 2]]})
        else:
            targets.append({"position": p, "orientation": T[:3, :3].tolist()})
    if not targets and not problems:
        problems.append("goals: no reach or at goal (a modsyn task needs at least one target)")

    obstacles = {"boxes": [], "spheres": [], "cylinders": []}
    for k, o in enumerate(data.get("obstacles", []) or []):
        oname = f" {o.get('name')}" if isinstance(o, dict) and o.get("name") else ""
        where = f"obstacles[{k}] (ID {o.get('ID', '?') if isinstance(o, dict) else '?'}{oname})"
        coll = o.get("collision", []) if isinstance(o, dict) else []
        coll = coll if isinstance(coll, list) else [coll]
        if not coll:
            notes.append(f"{where}: no collision geometry (visual only): nothing to collide with")
        for j, g in enumerate(coll):
            got = _geometry(g, f"{where} collision[{j}]", base_dir, problems, notes)
            if got is not None:
                obstacles[got[0]].append(got[1])

    if problems:
        raise CobraError(f"{label}: " + "; ".join(problems))
    if order:
        rank = {gid: i for i, gid in enumerate(order)}
        perm = sorted(range(len(targets)), key=lambda i: (rank.get(ids[i], len(rank)), i))
        targets, tolerances = [targets[i] for i in perm], [tolerances[i] for i in perm]
        notes.append(f"allGoalsFulfilledInOrder: targets in the order {[ids[i] for i in perm]}")
    eps_p = min(t[0] for t in tolerances)
    rotations = [t[1] for t in tolerances if t[1] is not None]
    tolerance = {"position": eps_p}
    if rotations:
        tolerance["orientation"] = min(rotations)
    if len(rotations) < len(tolerances):
        tolerance["axis"] = FREE_AXIS
    if len(set(tolerances)) > 1:
        notes.append(f"goals' tolerances differ; the strictest apply to all: position {eps_p:g} m"
                     + (f", orientation {min(rotations):g} rad" if rotations else ""))
    d = {"name": name, "targets": targets, "obstacles": {k: v for k, v in obstacles.items() if v},
         "tolerance": tolerance}
    if base is not None and not np.allclose(base, np.eye(4), atol=0):
        d["base"] = {"position": [float(v) for v in base[:3, 3]], "orientation": base[:3, :3].tolist()}
    if checks:
        d["checks"] = checks
    try:
        task = Task.from_dict(d)
    except TaskError as e:
        raise CobraError(f"{label}: as a modsyn task, {e}") from None
    return CobraImport(task, tuple(notes))


def import_cobra(path: str | Path) -> CobraImport:
    path = Path(path)
    try:
        data = load_data_file(path)
    except (OSError, ValueError) as e:
        raise CobraError(str(e) if str(path) in str(e) else f"{path}: {e}") from None
    return cobra_task(data, path)


def _identity_tolerance(eps_p, eps_r):
    names, values = ["r_sph"], [[0.0, eps_p]]
    if eps_r is not None:
        names.append("Theta_R")
        values.append([0.0, eps_r])
    return {"toleranceProjection": names, "tolerance": values}


def export_cobra(task: Task) -> dict:
    """The CoBRA task of a modsyn task. Refused (CobraError, naming the field): position + axis targets unless the
    axis is free (CoBRA bounds the whole rotation error), a payload, the occupancy grid's voxels are written as
    boxes. Cost weights have no place in a CoBRA task and are not written."""
    problems = []
    if task.payload > 0:
        problems.append(f"payload: {task.payload} kg at the tip has no CoBRA form")
    goals = []
    for i, t in enumerate(task.targets):
        T = np.eye(4)
        T[:3, 3] = t.position
        if t.full_pose:
            T[:3, :3] = t.orientation
            tol = _identity_tolerance(task.eps_p, task.eps_r)
        elif task.eps_n >= FREE_AXIS:
            T[:3, :3] = rotation_about(t.axis)
            tol = _identity_tolerance(task.eps_p, None)
        else:
            problems.append(f"targets[{i}]: a position + axis target (axis tolerance {task.eps_n:g}) has no CoBRA "
                            "form: CoBRA's tolerances bound the whole rotation error")
            continue
        goals.append({"ID": str(i + 1), "type": "reach", "goalPose": {"nominal": T.tolist(), **tol}})
    if problems:
        raise CobraError(f"task {task.name}: " + "; ".join(problems))
    obstacles = []
    for k, o in enumerate(task.obstacles):
        if o.kind == "box":
            geom = {"type": "box", "parameters": {"x": float(o.size[0]), "y": float(o.size[1]), "z": float(o.size[2])}}
        elif o.kind == "sphere":
            geom = {"type": "sphere", "parameters": {"r": o.radius}}
        else:
            geom = {"type": "cylinder", "parameters": {"r": o.radius, "z": o.length}}
        geom["pose"] = o.placement.tolist()
        obstacles.append({"ID": str(k + 1), "name": f"{o.kind} {k + 1}", "collision": [geom]})
    parts = ["q", "tau"] if "torque" in task.checks else ["q"]
    base = np.eye(4) if task.base is None else task.base
    constraints = [{"type": "joint", "parts": parts}, {"type": "selfCollisionFree"}, {"type": "collisionFree"},
                   {"type": "allGoalsFulfilled"}, {"type": "basePlacement", "pose": {"nominal": base.tolist()}}]
    header = {"ID": task.name, "version": "2022", "taskName": task.name, "tags": ["modsyn"],
              "timeStepSize": 0.01, "gravity": list(GRAVITY)}
    return {"header": header, "obstacles": obstacles, "constraints": constraints, "goals": goals}
