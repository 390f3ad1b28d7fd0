"""Build a custom catalogue in Python and design an arm with it.

    python examples/custom_set.py

A small kit: one mount, one actuator, two tube lengths, a tool. Connector types encode which module may follow which:
a module may follow another when the other's `output` is among its `inputs`.
"""
import math

from modsyn import Arrangement, Joint, Module, ModuleSet, Origin, Robot, Shape, Target, Task
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.search import Budget, search


def tube(name, length, twist=0.0, mass_per_m=0.5):
    """A tube along x; its output turns the next joint axis by `twist` about the tube."""
    return Module(name, "link", inputs=("flange",), output="socket",
                  transform=Origin((length, 0, 0.04), (twist, 0, 0)),
                  mass=0.1 + mass_per_m * length, com=(length / 2, 0, 0.02),
                  inertia=(0, mass_per_m * length ** 3 / 12, mass_per_m * length ** 3 / 12, 0, 0, 0),
                  shapes=(Shape("cylinder", (0.015, length), Origin((length / 2, 0, 0.02), (0, math.pi / 2, 0))),))


kit = ModuleSet("printed-kit", [
    Module("mount", "base", inputs=(), output="socket"),
    Module("servo", "actuator", inputs=("socket",), output="flange", transform=Origin((0, 0, 0.03)), mass=0.2,
           com=(0, 0, 0.015), inertia=(1e-4, 1e-4, 1e-4, 0, 0, 0), joint=Joint(-2.5, 2.5, peak_torque=6.0),
           shapes=(Shape("box", (0.05, 0.04, 0.026), Origin((0, 0, 0.015))),)),
    tube("tube-0.2", 0.2),
    tube("tube-0.4", 0.4),
    tube("elbow-0.2", 0.2, twist=math.pi / 2),
    Module("pen", "end_effector", inputs=("flange",), output=None, transform=Origin((0, 0, 0.05)),
           mass=0.02, com=(0, 0, 0.025)),
], n_max=9, description="a small 3D-printed kit")

if __name__ == "__main__":
    reg = registry()
    # targets this kit can reach: the tip poses of a known arm at two joint configurations
    known = Robot(Arrangement.parse(kit, "mount > servo > elbow-0.2 > servo > tube-0.4 > servo > pen"))
    poses = [known.fk(q) for q in ([0.3, 0.5, -1.0], [-0.8, -0.2, 1.2])]
    task = Task(tuple(Target(T[:3, 3], T[:3, 2]) for T in poses))
    stack = EvaluatorStack([reg.evaluator("casadi-ik"), reg.evaluator("torque")])
    result = search(task, kit, reg.searcher("best-first"), stack, reg.heuristic("ha-nlp"), Budget(seconds=20))
    answer = result.answer
    print("feasible" if result.feasible else "best infeasible", answer.arrangement, f"cost {answer.cost:.3f}")
