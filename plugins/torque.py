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
        """The test of one pose (`robot` at the task's base pose)."""
        return within_torque_limits(self._torques(robot, task.payload, q), robot.chain.peak_torque, self.margin)

    def _torques(self, robot, payload, q):
        """Static torques at q, with the robot's Data kept between calls: the IK asks for many poses of one robot in
        a row, and making a Data costs more than the RNEA."""
        s = self._scratch
        if s is None or s[0] is not robot or s[1] != payload:
            s = self._scratch = (robot, payload, robot.gravity_model(payload).createData())
        return robot.gravity_torques(q, payload, s[2])

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        if previous is None:
            raise ValueError("the torque evaluator checks IK solutions: put an IK evaluator (casadi-ik) before it")
        robot = robot.for_task(task)  # at the task's base pose: gravity acts in the world
        peak = robot.chain.peak_torque
        out = []
        for r in previous.targets:
            tau = self._torques(robot, task.payload, r.joint_angles)
            if not r.reached or within_torque_limits(tau, peak, self.margin):
                out.append(TargetResult(r.reached, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                        tau, r.failure, r.alternatives, r.orientation_error))
                continue
            found = None
            for k, q in enumerate(r.alternatives):  # only after an IK without the pose checks
                t2 = self._torques(robot, task.payload, q)
                if within_torque_limits(t2, peak, self.margin) and not robot.collision_checker_for(task).collides(q):
                    ep, ea, er = task.targets[len(out)].errors(robot.fk(q))
                    found = TargetResult(True, q, ep, ea, 0.0, t2, "", r.alternatives[k + 1:], er)
                    break
            out.append(found or TargetResult(False, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                             tau, "torque", [], r.orientation_error))
        return Evaluation(previous.arrangement, out, previous.cost, previous.evaluators + (self.name,))


@hookimpl
def modsyn_evaluators():
    return [Torque]
