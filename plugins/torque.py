"""`torque`: static gravity torques at each IK solution (pinocchio RNEA at zero velocity, task payload at the tip)
against each actuator's peak torque. It is a pose check (`modsyn.interfaces.PoseCheck`): an IK evaluator that takes
the stack's `refusal` picks only solutions within limits, so here it only verifies. After an IK evaluator that does
not, where the IK winner is overloaded, the other pose solutions of that target are tried (collision-checked first);
a target with none within limits is not reached."""
from __future__ import annotations

from modsyn.chain import within_torque_limits
from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, between


class Torque(Configurable):
    name = "torque"
    description = "static gravity torque of every actuator at each IK solution vs its peak torque (pinocchio RNEA)"
    options = {"margin": Option(1.0, float, "fraction of each actuator's peak torque that may be used",
                                between(0.0, 1.0, open_low=True))}

    def __init__(self, registry=None, *, margin):
        self.margin = float(margin)
        self._scratch = None  # (robot, payload, its gravity model's Data) of the last pose checked

    def accepts(self, robot, task, q) -> bool:
        """The test of one pose (`robot` at the task's base pose). The IK asks it of many poses of one robot in a
        row, so the robot's Data is kept between calls."""
        s = self._scratch
        if s is None or s[0] is not robot or s[1] != task.payload:
            s = self._scratch = (robot, task.payload, robot.gravity_model(task.payload).createData())
        return within_torque_limits(robot.gravity_torques(q, task.payload, s[2]), robot.chain.peak_torque,
                                    self.margin)

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        if previous is None:
            raise ValueError("the torque evaluator checks IK solutions: put an IK evaluator (casadi-ik) before it")
        robot = robot.for_task(task)  # at the task's base pose: gravity acts in the world
        peak = robot.chain.peak_torque
        checker = robot.collision_checker_for(task)
        out = []
        for r in previous.targets:
            tau = robot.gravity_torques(r.joint_angles, task.payload)
            if not r.reached or within_torque_limits(tau, peak, self.margin):
                out.append(TargetResult(r.reached, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                        tau, r.failure, r.alternatives, r.orientation_error))
                continue
            found = None
            for k, q in enumerate(r.alternatives):
                t2 = robot.gravity_torques(q, task.payload)
                if within_torque_limits(t2, peak, self.margin) and not checker.collides(q):
                    ep, ea, er = task.targets[len(out)].errors(robot.fk(q))
                    found = TargetResult(True, q, ep, ea, 0.0, t2, "", r.alternatives[k + 1:], er)
                    break
            out.append(found or TargetResult(False, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                             tau, "torque", [], r.orientation_error))
        return Evaluation(previous.arrangement, out, previous.cost, previous.evaluators + (self.name,))


@hookimpl
def modsyn_evaluators():
    return [Torque]
