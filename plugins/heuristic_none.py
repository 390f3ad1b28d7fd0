"""`none`: no estimate of what is still to come, h = -cost(A): best-first search becomes uniform-cost search and
evaluates complete robots in order of increasing cost, so the first feasible robot it finds is the cheapest."""
from __future__ import annotations

import numpy as np

from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable


class NoHeuristic(Configurable):
    name = "none"
    description = "uniform cost: h = -(w_J N_J + w_M M) of the child, so search goes by increasing cost"
    options = {}

    def __init__(self, registry=None):
        pass

    def score(self, parent, children, task):
        return -np.array([task.cost(c) for c in children])


@hookimpl
def modsyn_heuristics():
    return [NoHeuristic]
