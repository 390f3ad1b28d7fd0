"""Evaluator plugin `workspace-box`: a reached target also needs every joint origin (and the tip) inside an
axis-aligned box, e.g. a cell's safety fence. It judges the IK solutions of the evaluator before it in the stack:
where the winning solution leaves the box, the other pose solutions of that target are tried (collision-checked);
a target with none inside is not reached (failure "workspace")."""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, one_of

DEFAULT_BOX = [[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]


class WorkspaceBox(Configurable):
    name = "workspace-box"
    description = "every joint origin and the tip inside an axis-aligned box at each IK solution (needs an IK before)"
    # options declared once: modsyn types, checks and fills them before __init__ (modsyn.interfaces.Option)
    options = {
        "workspace": Option(DEFAULT_BOX, list, "box corners [[xmin, ymin, zmin], [xmax, ymax, zmax]] in m"),
        "workspace_points": Option("joints", str, "what must stay inside: joints (every joint origin and the tip) "
                                                  "or tip", one_of("joints", "tip")),
    }

    def __init__(self, registry=None, *, workspace, workspace_points):
        box = np.asarray(DEFAULT_BOX if workspace is None else workspace, dtype=float)
        if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[0] > box[1]):
            raise ValueError(f"workspace-box: workspace must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] with "
                             f"min <= max, got {workspace!r}")
        if workspace_points not in ("joints", "tip"):
            raise ValueError(f"workspace-box: workspace_points is joints or tip, got {workspace_points!r}")
        self.lower, self.upper = box
        self.points = workspace_points
        self.count = 0
        self.outside_targets: tuple[int, ...] = ()

    def prepare(self, module_set, task) -> None:
        """Once per search, before the clock: targets outside the box can never be reached; remember them."""
        self.outside_targets = tuple(i for i, t in enumerate(task.targets) if not self.inside(t.position[None]))

    def inside(self, points) -> bool:
        p = np.asarray(points, dtype=float)
        return bool(np.all(p >= self.lower - 1e-12) and np.all(p <= self.upper + 1e-12))

    def checked_points(self, robot, q, data=None) -> np.ndarray:
        data = data or robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, np.asarray(q, dtype=float))
        tip = data.oMf[robot.tip_frame].translation
        if self.points == "tip":
            return tip[None].copy()
        joints = [data.oMi[j].translation for j in range(1, robot.model.njoints)]
        return np.array(joints + [tip])

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        if previous is None:
            raise ValueError("workspace-box checks IK solutions: put an IK evaluator (casadi-ik) before it")
        self.count += 1
        data = robot.model.createData()
        checker = robot.collision_checker_for(task)
        out = []
        for i, r in enumerate(previous.targets):
            if not r.reached or self.inside(self.checked_points(robot, r.joint_angles, data)):
                out.append(r)
                continue
            target, found = task.targets[i], None
            for k, q in enumerate(r.alternatives):
                if not self.inside(self.checked_points(robot, q, data)) or checker.collides(q):
                    continue
                T = robot.fk(q, data)
                ep, ea = float(np.linalg.norm(T[:3, 3] - target.position)), 1.0 - float(T[:3, 2] @ target.axis)
                if ep <= task.eps_p and ea <= task.eps_n:
                    found = TargetResult(True, q, ep, ea, 0.0, r.torques, "", r.alternatives[k + 1:])
                    break
            out.append(found or TargetResult(False, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                             r.torques, "workspace", []))
        return Evaluation(previous.arrangement, out, previous.cost, previous.evaluators + (self.name,),
                          extra=dict(previous.extra))


@hookimpl
def modsyn_evaluators():
    return [WorkspaceBox]
