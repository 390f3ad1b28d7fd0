"""`portfolio`: searchers taking turns on one search, one new evaluation each.

Every member runs as its own generator on the same context, so they share its budget, its cache (a robot one member
evaluated is answered to the others uncounted) and its incumbent (the anytime search prunes with a robot the genetic
algorithm found). A turn ends when the member has made one new evaluation (or, for a member that only expands or
decodes, after `MAX_QUIET` steps without one), so each member gets an equal share of the evaluations, however long
each spends between them. A member that ends leaves the others to go on.

Why: on a catalogue no network was trained for, the learned heuristic's first robot is often found in a few
evaluations and sometimes not at all in the budget (BENCHMARKS.md, "Any kit"); the genetic algorithm finds one on
nearly every set, a few seconds later. Taking turns keeps the first within about twice the better member's
evaluations on every set.
"""
from __future__ import annotations

from modsyn.hookspecs import hookimpl
from modsyn.interfaces import Configurable, Option

MAX_QUIET = 200  # steps without a new evaluation that end a turn (a generator may yield after each expansion)


def _members(value: str) -> str | None:
    names = [n.strip() for n in value.split(",") if n.strip()]
    if len(names) < 2:
        return "must name at least two searchers, comma-separated"
    if "portfolio" in names:
        return "cannot hold itself"
    return None


class Portfolio(Configurable):
    name = "portfolio"
    description = "searchers taking turns, one new evaluation each (e.g. the anytime search and the genetic algorithm)"
    options = {"members": Option("anytime,genetic", str, "the searchers, comma-separated, each with its defaults",
                                 _members)}

    def __init__(self, registry=None, *, members):
        if registry is None:
            from modsyn.registry import registry as default
            registry = default()
        self.members = [registry.searcher(n.strip()) for n in members.split(",") if n.strip()]

    def run(self, ctx):
        runs = [m.run(ctx) for m in self.members]
        while runs:
            for run in list(runs):
                start = ctx.evaluations
                try:
                    for _ in range(MAX_QUIET):
                        yield next(run)
                        if ctx.evaluations > start:
                            break
                except StopIteration:
                    runs.remove(run)


@hookimpl
def modsyn_searchers():
    return [Portfolio]
