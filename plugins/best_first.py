"""`best-first`: Algorithm 1 of the paper. The open set is keyed by the heuristic h (highest first); a popped complete
robot is evaluated, a popped partial one is expanded and all its children are scored by the heuristic in one call."""
from __future__ import annotations

import heapq
import itertools

from modsyn.arrangement import Arrangement
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable


class BestFirst(Configurable):
    name = "best-first"
    description = "best-first search over the module tree (Algorithm 1), guided by a heuristic plugin"
    options = {}

    def __init__(self, registry=None):
        pass

    def run(self, ctx):
        if ctx.heuristic is None:
            raise ValueError("best-first search needs a heuristic (e.g. none, ha-nlp, dqn)")
        order = itertools.count()  # ties pop first-in first-out, so equal h values keep a deterministic order
        # the module tree gives every arrangement one parent, so nothing is pushed twice
        open_set = [(0.0, next(order), Arrangement(ctx.module_set))]
        while open_set:
            _, _, node = heapq.heappop(open_set)
            if node.complete:
                ctx.evaluate(node)
                yield node
                continue
            children = node.children()
            if not children:
                continue
            h = ctx.score(node, children)
            for child, value in zip(children, h):
                heapq.heappush(open_set, (-float(value), next(order), child))


@hookimpl
def modsyn_searchers():
    return [BestFirst]
