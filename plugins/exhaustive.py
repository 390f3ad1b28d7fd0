"""`exhaustive`: pruned exhaustive search after Althoff et al. (2019).

Complete arrangements are enumerated cheapest first by a uniform-cost search over the module tree: a heap of partial
arrangements keyed on their cost w_J N_J + w_M M. Module masses and the weights are non-negative, so a child never
costs less than its parent and complete robots leave the heap in order of cost; the first feasible one is therefore
optimal, and the search stops there unless told to go on.

By default (`order=bound`) a partial arrangement is keyed on a lower bound of the cost of its cheapest completion
that can pass the length check (its cost plus the least cost any valid completion adding enough reach must add).
Complete robots still leave the heap in exactly the order of cost (the key never exceeds the cost of any completion
that is not pruned), but the cheap short prefixes, which with n_max = 16 can always be extended to enough reach and
so are never pruned themselves, wait in the heap until robots of that cost are due instead of flooding it: on far
targets the plain key spends its whole budget expanding them. `order=cost` is the plain key.

Before any IK, the necessary checks of `modsyn.bounds.Pruner` (length, base, torque) discard arrangements that
cannot be feasible under the evaluators of the stack, so no feasible robot is ever pruned.

The least key in the heap is a certified lower bound on the cost of every feasible robot not yet evaluated; it is
published as `ctx.lower_bound`, so a run that ends at its first feasible robot reports a gap of 0.

`pruned[check]` counts the complete arrangements a check removed, a pruned subtree counting all its completions;
`pruned_nodes[check]` counts the search-tree nodes it cut.
"""
from __future__ import annotations

import heapq

from modsyn.arrangement import Arrangement
from modsyn.bounds import CHECKS
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option, one_of

ORDERS = ("bound", "cost")


class Exhaustive(Configurable):
    name = "exhaustive"
    description = ("pruned exhaustive search (Althoff et al. 2019): complete robots cheapest first, length, base "
                   "and static-torque checks before any IK")
    options = {
        "stop_at_first": Option(True, bool, "stop at the first feasible robot, which is optimal in this order; false: "
                                            "go on through every arrangement until the budget"),
        "order": Option("bound", str, "heap key of a partial arrangement: bound (its cost plus the least cost a "
                                      "completion with enough reach adds) | cost (its own cost); complete robots come "
                                      "in cost order either way", one_of("bound", "cost")),
    }

    def __init__(self, registry=None, *, stop_at_first, order):
        self.stop_at_first, self.order = stop_at_first, order  # typed and checked by the option table
        self.pruned = {c: 0 for c in CHECKS}
        self.pruned_nodes = {c: 0 for c in CHECKS}

    def run(self, ctx):
        ms, task = ctx.module_set, ctx.task
        if task.w_joints < 0 or task.w_mass < 0:
            raise ValueError("exhaustive: cost order needs non-negative weights")
        pruner = ctx.pruner
        self.pruned = {c: 0 for c in CHECKS}
        self.pruned_nodes = {c: 0 for c in CHECKS}
        ctx.stats["pruned"] = self.pruned  # the same dicts, so the counts stay current while the search runs
        ctx.stats["pruned_nodes"] = self.pruned_nodes

        # entries (key, length, indices, node): ties go to the shorter, then the lexicographically smaller
        # arrangement, so the order is the same on every run
        heap = [(0.0, 0, (), Arrangement(ms))]
        while heap:
            # every arrangement cheaper than the least key has left the heap: evaluated, or pruned by a check
            ctx.lower_bound = heap[0][0]
            _, _, idx, node = heapq.heappop(heap)
            if node.complete:
                ev = ctx.evaluate(node, verdict=True)  # a budget that ends here leaves the bound published before the pop
                yield ev
                if ev.feasible and self.stop_at_first:
                    ctx.lower_bound = ev.cost
                    return
                continue
            for child, cost, bound, why in pruner.expand(node):
                if why is not None:
                    self.pruned[why] += pruner.completions(child)
                    self.pruned_nodes[why] += 1
                    continue
                heapq.heappush(heap, (_key(self.order, child, cost, bound), len(child), child.indices, child))
            ctx.lower_bound = heap[0][0] if heap else float("inf")
            # expanding asks the budget too, so a long stretch of pruning without evaluations still stops on time
            yield None
        ctx.lower_bound = float("inf")


def _key(order: str, child, cost: float, bound: float | None = None) -> float:
    if order == "bound" and not child.complete:
        # a hair below the bound: its sums run in another order than the completions' own costs
        return bound - 1e-12
    return cost


@hookimpl
def modsyn_searchers():
    return [Exhaustive]
