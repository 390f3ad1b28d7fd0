"""`ompl-motion`: a collision-free joint-space path between the IK solutions of consecutive targets (1 -> 2 -> ... -> N,
in task order), planned with OMPL, checked with the robot's exact pinocchio + coal collision checker.

It runs after an IK evaluator and only ever takes targets away: when a segment finds no path within its time limit,
the target at the end of that segment is marked not reached (failure "motion", IK joint angles kept), so the robot is
infeasible under this evaluator. A robot whose IK already misses a target is not planned at all.

`Evaluation.extra["motion"]` lists the segments, `from`/`to` being 0-based positions in `Evaluation.targets`:
`{"from", "to", "success", "length" (joint-space path length, rad), "seconds" (planning), "simplify_seconds",
"waypoints", "path" (joint vectors, URDF joint order)}`, plus a `message` on a failed segment. A failed segment has
length 0, no waypoints and an empty path.

Motion-check resolution: OMPL checks an edge at evenly spaced states no further apart than `resolution` times the
extent of the joint space (its diagonal: 2 pi sqrt(n) for n joints limited to [-pi, pi]). A joint-space step d moves
a body point by at most d * sqrt(sum_j r_j^2), r_j its distance from joint j's axis. The default 0.001 is a step of
0.009 rad for 2 joints, 0.013 rad for 4 and 0.017 rad for 7: for a 1 m arm of 7 joints at most 4.4 cm per step in the
worst case (every joint adding up at full lever), typically well under 2 cm, against 3.6 cm link tubes and obstacle
boards of a few cm. OMPL's own default (0.01) would be ten times coarser, enough to step a link through a shelf. The
cost is linear in 1/resolution; an exact check costs 10-25 us here, so a 3 rad edge of a 4-joint arm about 5 ms.

Repeatability: OMPL's random generators take their seeds from one global generator, reseeded here before every
segment (from `seed`, the module names and the segment's index), so a robot gets the same paths whatever was
planned before it. RRTConnect stops at its first solution, so results repeat exactly unless a segment is solved
right at its time limit.
"""
from __future__ import annotations

import zlib

import numpy as np

from modsyn.evaluation import Evaluation, TargetResult
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, at_least, between


def _ompl():
    # Imported on first use: a process that never plans (most CLI commands) never loads OMPL.
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou
    return ob, og, ou


def geometric_planners() -> list[str]:
    """Names of the OMPL geometric planners that this build of OMPL exposes to Python."""
    ob, og, _ = _ompl()
    return sorted(n for n in dir(og) if isinstance(getattr(og, n), type) and issubclass(getattr(og, n), ob.Planner))


class OmplMotion(Configurable):
    name = "ompl-motion"
    description = ("collision-free joint-space path between consecutive targets' IK solutions "
                   "(OMPL RRTConnect, pinocchio + coal)")
    options = {
        "planner": Option("RRTConnect", str, "OMPL geometric planner (a class name of ompl.geometric)"),
        "time_limit": Option(1.0, float, "planning seconds per segment; a segment not solved in time fails",
                             between(0.0, 3600.0, open_low=True)),
        "resolution": Option(0.001, float, "motion-check step as a fraction of the joint space's extent (OMPL's "
                                           "default: 0.01)", between(0.0, 1.0, open_low=True)),
        "simplify": Option(True, bool, "shorten and smooth each found path with OMPL's path simplifier"),
        "seed": Option(1, int, "seed of OMPL's random generators (combined with the module names and the segment)",
                       at_least(0)),
    }

    def __init__(self, registry=None, *, planner, time_limit, resolution, simplify, seed):
        # typed and checked by the option table (Configurable); only OMPL itself knows its planners
        self.planner, self.time_limit, self.resolution, self.simplify, self.seed = \
            planner, time_limit, resolution, simplify, seed
        known = geometric_planners()
        if self.planner not in known:
            raise ValueError(f"ompl-motion: unknown planner {self.planner!r}; OMPL has: {', '.join(known)}")

    def evaluate(self, robot, task, previous=None) -> Evaluation:
        if previous is None:
            raise ValueError("the ompl-motion evaluator plans between IK solutions: put an IK evaluator (casadi-ik) "
                             "before it")
        targets = list(previous.targets)
        extra = dict(previous.extra)
        if not previous.feasible:
            extra["motion"] = []
            extra["motion_note"] = (f"not planned: the IK solutions reach only {previous.n_reached} of "
                                    f"{len(targets)} targets")
            return Evaluation(previous.arrangement, targets, previous.cost, previous.evaluators + (self.name,),
                              extra=extra)
        lower, upper = robot.chain.lower, robot.chain.upper
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError(f"ompl-motion needs finite joint limits as its state-space bounds; {robot.arrangement} "
                             f"has [{lower.tolist()}, {upper.tolist()}]")
        checker = robot.collision_checker_for(task)
        segments = []
        for i in range(len(targets) - 1):
            seg = self._plan(robot, checker, targets[i].joint_angles, targets[i + 1].joint_angles,
                             self._segment_seed(robot, i))
            seg = {"from": i, "to": i + 1, **seg}
            if not seg["success"]:
                seg["message"] = (f"no collision-free joint-space path from target {i + 1} to target {i + 2} found "
                                  f"by {self.planner} in {self.time_limit:g} s")
                r = targets[i + 1]
                targets[i + 1] = TargetResult(False, r.joint_angles, r.position_error, r.axis_error, r.penetration,
                                              r.torques, "motion", r.alternatives)
            segments.append(seg)
        extra["motion"] = segments
        return Evaluation(previous.arrangement, targets, previous.cost, previous.evaluators + (self.name,),
                          extra=extra)

    def _segment_seed(self, robot, i: int) -> int:
        words = np.random.SeedSequence([self.seed & 0xFFFFFFFF, zlib.crc32(str(robot.arrangement).encode()), i])
        # OMPL ignores a seed of 0
        return int(words.generate_state(1)[0]) % 0x7FFFFFFF + 1

    def _plan(self, robot, checker, qa, qb, seed: int) -> dict:
        n = robot.n_joints
        if n == 0:  # nothing moves (OMPL has no 0-dimensional space)
            return {"success": True, "length": 0.0, "seconds": 0.0, "simplify_seconds": 0.0, "waypoints": 2,
                    "path": [[], []]}
        ob, og, ou = _ompl()
        level = ou.getLogLevel()
        # OMPL informs on stdout at every solve, and calls every reseed after the first an error (it is not one:
        # the generators made after it, which are all this plan uses, follow the new seed)
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        try:
            ou.RNG.setSeed(seed)
            space = ob.RealVectorStateSpace(n)
            bounds = ob.RealVectorBounds(n)
            for j in range(n):
                bounds.setLow(j, float(robot.chain.lower[j]))
                bounds.setHigh(j, float(robot.chain.upper[j]))
            space.setBounds(bounds)
            ss = og.SimpleSetup(space)
            collides = checker.collides
            # Every OMPL object stays local to this call and is freed on return: ones still alive at interpreter
            # exit are what nanobind reports as "leaked" (seen with module-level planning scripts, never from here).
            ss.setStateValidityChecker(lambda s: not collides([s[j] for j in range(n)]))
            si = ss.getSpaceInformation()
            si.setStateValidityCheckingResolution(self.resolution)
            start, goal = space.allocState(), space.allocState()
            for j in range(n):
                start[j] = float(qa[j])
                goal[j] = float(qb[j])
            ss.setStartAndGoalStates(start, goal)
            ss.setPlanner(getattr(og, self.planner)(si))
            ss.solve(self.time_limit)
            seconds = float(ss.getLastPlanComputationTime())
            # RRTConnect and others report the closest approach on failure: only an exact path counts.
            if not ss.haveExactSolutionPath():
                return {"success": False, "length": 0.0, "seconds": seconds, "simplify_seconds": 0.0,
                        "waypoints": 0, "path": []}
            simplify_seconds = 0.0
            if self.simplify:
                # Without a duration, OMPL simplifies until nothing improves: the same path for the same seed.
                ss.simplifySolution()
                simplify_seconds = float(ss.getLastSimplificationTime())
            path = ss.getSolutionPath()
            Q = [[float(path.getState(k)[j]) for j in range(n)] for k in range(path.getStateCount())]
            return {"success": True, "length": float(path.length()), "seconds": seconds,
                    "simplify_seconds": simplify_seconds, "waypoints": len(Q), "path": Q}
        finally:
            ou.setLogLevel(level)


@hookimpl
def modsyn_evaluators():
    return [OmplMotion]
