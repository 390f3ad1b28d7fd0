"""`torque`: static gravity torques at each IK solution (pinocchio RNEA at zero velocity, task payload at the tip)
against each actuator's peak torque. Where the IK winner is overloaded, the other pose solutions of that target are
tried (collision-checked first); a target with none within limits is not reached."""
from __future__ import annotations

import numpy as np

from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl


class Torque:
    name = "torque"
    description = "static gravity torque of every actuator at each IK solution vs its peak torque (pinocchio RNEA)"
    options = {"margin": (1.0, "fraction of each actuator's peak torque that may be used")}

    def __init__(self, registry=None, margin=1.0):
        self.margin = float(margin)
        self.count = 0

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        if previous is None:
            raise ValueError("the torque evaluator checks IK solutions: put an IK evaluator (casadi-ik) before it")
        self.count += 1
        limit = robot.chain.peak_torque * self.margin
        checker = robot.collision_checker_for(task)
        out = []
        for r in previous.targets:
            tau = robot.gravity_torques(r.joint_angles, task.payload)
            if not r.reached or np.all(np.abs(tau) <= limit):
                out.append(TargetResult(r.reached, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                        tau, r.failure, r.alternatives))
                continue
            found = None
            for k, q in enumerate(r.alternatives):
                t2 = robot.gravity_torques(q, task.payload)
                if np.all(np.abs(t2) <= limit) and not checker.collides(q):
                    T = robot.fk(q)
                    p, n = task.targets[len(out)].position, task.targets[len(out)].axis
                    found = TargetResult(True, q, float(np.linalg.norm(T[:3, 3] - p)), 1.0 - float(T[:3, 2] @ n),
                                         0.0, t2, "", r.alternatives[k + 1:])
                    break
            out.append(found or TargetResult(False, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                             tau, "torque", []))
        return Evaluation(previous.arrangement, out, previous.cost, previous.evaluators + (self.name,))


@hookimpl
def modsyn_evaluators():
    return [Torque]
