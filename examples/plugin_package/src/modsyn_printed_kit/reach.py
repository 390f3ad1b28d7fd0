"""Heuristic plugin `reach`: h(child) = -cost(child) + weight x (fraction of the task's targets that the child
could still reach). "Could reach" is a length bound: the sum of the child's module offsets (modsyn's Chain.reach)
plus, for an unfinished arm, the longest single module offset of the catalogue for every slot left."""
from __future__ import annotations

import numpy as np

from modsyn.chain import Chain
from modsyn.hookspecs import hookimpl


class ReachHeuristic:
    name = "reach"
    description = "h = -cost + weight x fraction of targets within the child's reach bound (arm length)"
    # the older table form, {name: (default, help)}, still works: values arrive untyped and __init__ checks them
    options = {"weight": (1.0, "value of reaching all targets, in cost units (cost = w_J N_J + w_M M)")}

    def __init__(self, registry=None, weight=1.0):
        self.weight = float(weight)
        self._step: dict = {}

    def prepare(self, module_set, task) -> None:
        self._step_of(module_set)

    def _step_of(self, module_set) -> float:
        # the longest offset one module adds; cached per catalogue since score() runs thousands of times
        if module_set.key not in self._step:
            self._step[module_set.key] = max(float(np.linalg.norm(m.transform.xyz)) for m in module_set.modules)
        return self._step[module_set.key]

    def score(self, parent, children, task):
        distances = np.array([np.linalg.norm(t.position) for t in task.targets])
        h = np.empty(len(children))
        for k, child in enumerate(children):
            bound = Chain.of(child).reach
            if not child.complete:
                bound += (child.module_set.n_max - len(child)) * self._step_of(child.module_set)
            h[k] = -task.cost(child) + self.weight * float(np.mean(distances <= bound))
        return h


@hookimpl
def modsyn_heuristics():
    return [ReachHeuristic]
