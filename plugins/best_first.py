"""`best-first`: Algorithm 1 of the paper; `anytime`: bounded best-first that goes on improving and proving.

`best-first`: the open set is keyed by the heuristic h (highest first); a popped complete robot is evaluated, a popped
partial one is expanded and all its children are scored by the heuristic in one call. Every open node also carries a
lower bound on the cost of its cheapest completion that can pass the necessary checks (`modsyn.bounds.Pruner`), so
the least bound over the open set is a certified lower bound on the cheapest feasible cost, reported as
`ctx.lower_bound`. With `bound=true` (bounded best-first) nodes that fail a check are never pushed, and once a
feasible robot of cost c* is known no node whose bound reaches c* is pushed or expanded: none of its completions
could improve on c*. Before the first feasible robot only the checks prune, so the order of everything else, and the
robots evaluated up to the first, stay those of Algorithm 1.

`probe` (both searchers): before best-first, follow the heuristic's best child from the root to one complete robot
and evaluate it, its siblings waiting in the open set; then best-first as above, ordered by h alone (no bias stays in
the open set; it holds the probe path's siblings too, so what follows may differ from Algorithm 1's order). It saves
the returns to shallower nodes that a heuristic whose estimates fall with depth causes (docs/workcells.md). Unset, it
is what the heuristic asks for (`AsksProbe`), else off.

`anytime` (the default of `modsyn search`): bounded best-first, which goes on after the first feasible robot with
the incumbent's cost as the bound; the least bound over its open set is the reported lower bound. Other sources of
robots can take turns with it after the first robot, one evaluation each (`improve`, `*_share`):
- `neighbours`: arrangements one edit from the incumbent (drop a module or two adjacent ones, swap one module for
  another), then two (a drop and a swap), that are cheaper, pass the checks and are not yet evaluated, ranked by the
  heuristic before any evaluation; a better robot starts a new neighbourhood;
- `frontier`: the bounded best-first open set (with `restart`, a fresh one from the root at every better robot);
- `sweep`: the pruned exhaustive order (cheapest completion bound first) under the incumbent's cost. Its least open
  key is a bound that rises steadily; when the bound meets the incumbent's cost the search ends, proven (gap 0).
  `prove=true` (`modsyn search --prove`) adds it with 4 evaluations per turn.
Measured on 10 protocol sets (seed 101, hebi-11, 20 s; docs/search.md): bounded best-first alone had the lowest best
cost at 5, 10 and 20 s; taking turns with the neighbourhood or the sweep cost it best-cost early on (the sweep raised
the bound: mean gap 48% against 58% at 20 s), hence the default.
"""
from __future__ import annotations

import heapq
import itertools
import math

import numpy as np

from modsyn.arrangement import Arrangement
from modsyn.bounds import CHECKS, Pruner
from modsyn.hookspecs import hookimpl
from modsyn.interfaces import AsksProbe, Configurable, Option, at_least

# a node whose bound is within this of the incumbent's cost cannot improve on it (bounds carry rounding of 1e-12)
TOL = 1e-9
IMPROVERS = ("neighbours", "frontier", "sweep")
PROBE_HELP = ("first follow the heuristic's best child from the root to one complete robot, then best-first "
              "(default: as the heuristic asks, e.g. the network's file; else off, Algorithm 1)")
DIVES_HELP = ("dives: probe, then let the best open node start the next probe, and so on, so that every robot "
              "evaluated follows at most one path of expansions (default: as the heuristic asks; else off)")
EXPLORE = Option(0, int, "with dives, every k-th dive starts from the best open node of one depth, the depths in "
                         "turn (0: never)", at_least(0))


class Frontier:
    """The heuristic-ordered open set, with the bound of every open node kept beside it (lazily deleted)."""

    def __init__(self, ctx, pruner: Pruner, prune: bool, counts: dict, probe: bool = False, dives: bool = False,
                 explore: int = 0, member: int | None = None):
        self.ctx, self.pruner, self.prune, self.counts, self.dives = ctx, pruner, prune, counts, dives
        self.member = member  # order by this member of a `Portfolio` heuristic (None: by its `score`)
        # `explore` k: every k-th dive starts from the best open node of one depth, the depths taken in turn, so a
        # heuristic that rates one branch above every other cannot keep all dives in it. `levels` holds the heap's
        # entries again by depth; an entry taken from one is left in the other and skipped there (it is closed)
        self.explore, self.dives_started, self.level_turn = explore, 0, 0
        self.levels: dict[int, list] = {}
        self.order = itertools.count()  # ties pop first-in first-out, so equal h values keep a deterministic order
        root = Arrangement(ctx.module_set)
        self.heap = [(0.0, next(self.order), root, pruner.root_bound())]
        self.bounds = [(self.heap[0][3], self.heap[0][1])]
        self.closed: set[int] = set()
        # the probe: from the root, each node's best child next, until a complete robot is evaluated or the path
        # ends; its siblings wait in the heap as usual. `next` is its next node: open, but out of the heap
        self.next = self.heap.pop() if probe else None

    def incumbent(self) -> float:
        return self.ctx.best.cost if self.ctx.best is not None else math.inf

    def lower_bound(self) -> float:
        """Least bound over the open nodes: every cheaper arrangement has been evaluated or ruled out."""
        while self.bounds and self.bounds[0][1] in self.closed:
            heapq.heappop(self.bounds)
        return self.bounds[0][0] if self.bounds else math.inf

    def __bool__(self) -> bool:
        self._drop_closed(self.heap)
        return bool(self.heap) or self.next is not None

    def _drop_closed(self, heap) -> None:
        while heap and heap[0][1] in self.closed:
            heapq.heappop(heap)

    def _next_start(self):
        """The node the next dive starts from: the best open one, or with `explore`, every k-th time, the best open
        one of the next depth that has any."""
        self.dives_started += 1
        if self.explore and self.dives_started % self.explore == 0:
            for heap in self.levels.values():
                self._drop_closed(heap)
            depths = sorted(d for d, heap in self.levels.items() if heap)
            if depths:
                depth = next((d for d in depths if d > self.level_turn), depths[0])
                self.level_turn = depth
                return heapq.heappop(self.levels[depth])
        self._drop_closed(self.heap)
        return heapq.heappop(self.heap) if self.heap else None

    def step(self):
        """Pop one node and evaluate or expand it; returns the evaluation, or None after an expansion (or when a
        node was dropped). A budget that runs out inside leaves the node open, so the bound stays certified."""
        probing = self.next is not None  # once it is None the probe is over, for good
        if probing:
            (_, order, node, bound), self.next = self.next, None
        else:
            self._drop_closed(self.heap)
            _, order, node, bound = heapq.heappop(self.heap)
        try:
            return self._step(probing, order, node, bound)
        finally:
            if self.dives and probing and self.next is None:  # the dive ended: the best open node starts the next
                self.next = self._next_start()

    def _step(self, probing, order, node, bound):
        if self.prune and bound >= self.incumbent() - TOL:
            self.counts["incumbent"] += 1
            self.closed.add(order)
            return None
        if node.complete:
            ev = self.ctx.evaluate(node, verdict=True)
            self.closed.add(order)
            return ev
        kids, bounds = [], []
        for child, _, b, why in self.pruner.expand(node):
            if self.prune:
                if why is not None:
                    self.counts[why] += 1
                    continue
                if b >= self.incumbent() - TOL:
                    self.counts["incumbent"] += 1
                    continue
            kids.append(child)
            bounds.append(b)
        if kids:
            h = self.ctx.score(node, kids, self.member)
            entries = [(-float(value), next(self.order), child, b) for child, value, b in zip(kids, h, bounds)]
            if probing:
                self.next = min(entries, key=lambda e: e[:2])
            for e in entries:
                if e is not self.next:
                    heapq.heappush(self.heap, e)
                    if self.explore:
                        heapq.heappush(self.levels.setdefault(len(e[2]), []), e)
                heapq.heappush(self.bounds, (e[3], e[1]))
        self.closed.add(order)
        return None


class Turns:
    """The open sets of a `Portfolio` heuristic's members, one each, taking turns by evaluation: member k's dives go
    on until one evaluates a robot not evaluated before, then the next member's, each member taking `shares[k]`
    such turns per cycle (member 0 first). Each open set covers the whole tree alone, so robots evaluated by one are
    answered to the others from the cache, uncounted, and the highest of the least bounds is certified. Robots to
    the first grow to at most sum(shares) / shares[k] times member k's alone, so an estimate that rates a barren
    branch above all others costs a bounded multiple of a better member's robots, not the budget."""

    def __init__(self, ctx, frontiers: list[Frontier], shares):
        # the open sets share the pruning counts (`pruned_nodes`): a node pruned in two of them counts twice
        self.ctx, self.frontiers = ctx, frontiers
        self.order = [k for k, n in enumerate(shares) for _ in range(n)]
        self.turn = 0  # index into `order`

    def lower_bound(self) -> float:
        return max(f.lower_bound() for f in self.frontiers)

    def __bool__(self) -> bool:
        return all(self.frontiers)  # one exhausted open set: every robot is evaluated or ruled out

    def step(self):
        before = self.ctx.evaluations
        try:
            return self.frontiers[self.order[self.turn]].step()
        finally:
            if self.ctx.evaluations > before:
                self.turn = (self.turn + 1) % len(self.order)


class Sweep:
    """The pruned exhaustive order under the incumbent: complete robots leave in order of cost, so the least open key
    is a lower bound that only rises."""

    def __init__(self, ctx, pruner: Pruner):
        self.ctx, self.pruner = ctx, pruner
        self.heap = [(0.0, 0, (), Arrangement(ctx.module_set))]

    def lower_bound(self) -> float:
        return self.heap[0][0] if self.heap else math.inf

    def step(self, max_expansions: int = 200):
        """Expand until a complete robot is due, then evaluate it; None when only expansions happened."""
        for _ in range(max_expansions):
            if not self.heap:
                return None
            c_star = self.ctx.best.cost if self.ctx.best is not None else math.inf
            if self.heap[0][0] >= c_star - TOL:
                self.heap.clear()  # everything left costs at least c*: the incumbent is optimal
                return None
            key, length, idx, node = self.heap[0]
            if node.complete:
                ev = self.ctx.evaluate(node, verdict=True)  # popped only once evaluated: the bound stays certified
                heapq.heappop(self.heap)
                return ev
            heapq.heappop(self.heap)
            for child, cost, b, why in self.pruner.expand(node):
                if why is None and b < c_star - TOL:
                    # a hair below the bound: its sums run in another order than the completions' own costs
                    k = cost if child.complete else b - 1e-12
                    heapq.heappush(self.heap, (k, len(child), child.indices, child))
        return None


def neighbours(incumbent: Arrangement, pruner: Pruner, ctx, edits: int = 1) -> list[Arrangement]:
    """Arrangements cheaper than the incumbent that are valid, pass the necessary checks, are not yet evaluated and
    lie `edits` edits from it: 1, drop one module or two adjacent ones, or swap one module for another; 2, a drop and
    a swap together."""
    ms, idx = incumbent.module_set, incumbent.indices
    c_star = ctx.task.cost(incumbent)
    n = len(idx)
    drops = {idx[:k] + idx[k + w:] for k in range(1, n - 1) for w in (1, 2)}

    def swaps(seq):
        return {seq[:k] + (m,) + seq[k + 1:] for k in range(len(seq)) for m in range(len(ms)) if m != seq[k]}

    found = drops | swaps(idx) if edits == 1 else {s for d in drops for s in swaps(d)}
    out = []
    for seq in sorted(found):
        if not seq or len(seq) > ms.n_max:
            continue
        try:
            a = Arrangement(ms, seq)
        except ValueError:
            continue
        if not a.complete or a in ctx.cache or ctx.task.cost(a) >= c_star - TOL or pruner.reason(a) is not None:
            continue
        out.append(a)
    return out


def rank(ctx, candidates: list[Arrangement]) -> list[Arrangement]:
    """Candidates by the heuristic's score of their last module (one call per distinct parent), best first; ties by
    cost, then catalogue order."""
    by_parent: dict[tuple, list[Arrangement]] = {}
    for a in candidates:
        by_parent.setdefault(a.indices[:-1], []).append(a)
    scored = []
    for parent, kids in by_parent.items():
        h = ctx.score(Arrangement(ctx.module_set, parent), kids)
        scored.extend((-float(v), ctx.task.cost(a), a.indices, a) for a, v in zip(kids, h))
    scored.sort(key=lambda t: t[:3])
    return [t[3] for t in scored]


def _improvers(v) -> str | None:
    parts = [p.strip() for p in v.split(",") if p.strip()]
    if not parts or set(parts) - set(IMPROVERS):
        return f"must be a comma-separated list of {', '.join(IMPROVERS)}"
    return None


class BestFirst(Configurable):
    name = "best-first"
    description = "best-first search over the module tree (Algorithm 1), guided by a heuristic plugin"
    options = {"bound": Option(False, bool, "bounded best-first: drop nodes that fail a necessary check or cannot "
                                            "beat the incumbent's cost"),
               "probe": Option(None, bool, PROBE_HELP),
               "dives": Option(None, bool, DIVES_HELP),
               "explore": EXPLORE}

    def __init__(self, registry=None, *, bound, probe, dives, explore=0):
        self.bound = bound
        self.probe = probe
        self.dives = dives
        self.explore = explore

    def _setup(self, ctx):
        if ctx.heuristic is None:
            raise ValueError(f"{self.name} search needs a heuristic (e.g. none, ha-nlp, dqn)")
        pruner = ctx.pruner
        counts = {c: 0 for c in (*CHECKS, "incumbent")}
        if self.bound:
            ctx.stats["pruned_nodes"] = counts  # the same dict, so the counts stay current while the search runs
        return pruner, counts

    def _asks(self, ctx, what: str) -> bool:
        """probe / dives: the option where set, else what the heuristic asks for (`AsksProbe`), else off."""
        if getattr(self, what) is not None:
            return getattr(self, what)
        return isinstance(ctx.heuristic, AsksProbe) and bool(getattr(ctx.heuristic, f"wants_{what}")(ctx.module_set,
                                                                                                   ctx.task))

    def _frontier(self, ctx, pruner, prune, counts, probe: bool | None = None) -> "Frontier | Turns":
        """The open set: with dives and a `Portfolio` heuristic of several members, one per member taking turns."""
        dives = self._asks(ctx, "dives")
        if probe is None:
            probe = dives or self._asks(ctx, "probe")
        shares = ctx.turns() if dives else (1,)
        if len(shares) > 1:
            return Turns(ctx, [Frontier(ctx, pruner, prune, counts, probe, dives, self.explore, m)
                               for m in range(len(shares))], shares)
        return Frontier(ctx, pruner, prune, counts, probe, dives, self.explore)

    def run(self, ctx):
        pruner, counts = self._setup(ctx)
        frontier = self._frontier(ctx, pruner, self.bound, counts)
        while frontier:
            ctx.lower_bound = frontier.lower_bound()
            ev = frontier.step()
            ctx.lower_bound = frontier.lower_bound()
            if ev is not None:
                yield ev
            elif self.bound:
                yield None  # pruning asks the budget too


class Anytime(BestFirst):
    name = "anytime"
    description = ("bounded best-first to the first robot, then the incumbent's neighbourhood, best-first and a "
                   "cost-ordered sweep take turns; reports a certified lower bound and proves optimality")
    options = {
        "improve": Option("frontier", str, "sources of robots after the first, taking turns: any of neighbours, "
                                           "frontier, sweep", _improvers),
        "restart": Option(False, bool, "restart the best-first open set from the root at every better robot"),
        "frontier_share": Option(1, int, "evaluations the best-first open set takes per turn", at_least(1)),
        "sweep_share": Option(1, int, "evaluations the sweep takes per turn (more: the bound rises sooner)",
                              at_least(1)),
        "prove": Option(False, bool, "add the sweep, with at least 4 evaluations per turn, to close the gap sooner"),
        "probe": Option(None, bool, PROBE_HELP),
        "dives": Option(None, bool, DIVES_HELP),
        "explore": EXPLORE,
    }

    def __init__(self, registry=None, *, improve, restart, frontier_share, sweep_share, prove, probe, dives,
                 explore=0):
        super().__init__(registry, bound=True, probe=probe, dives=dives, explore=explore)
        parts = [p.strip() for p in improve.split(",") if p.strip()] + (["sweep"] if prove else [])
        self.improve = tuple(p for p in IMPROVERS if p in parts)
        self.restart = restart
        self.frontier_share = frontier_share
        self.sweep_share = max(sweep_share, 4) if prove else sweep_share
        self.prove = prove

    def run(self, ctx):
        pruner, counts = self._setup(ctx)
        # one list so that a restarted open set replaces the old one everywhere
        frontier = [self._frontier(ctx, pruner, True, counts)]
        sweep = Sweep(ctx, pruner) if "sweep" in self.improve else None
        ctx.stats["neighbourhoods"] = 0
        ctx.stats["restarts"] = 0
        best_bound = [-math.inf]

        def publish():
            # a bound certified once stays certified (what was ruled out stays ruled out), so keep the highest
            lb = frontier[0].lower_bound()
            if sweep is not None:
                lb = max(lb, sweep.lower_bound())
            best_bound[0] = max(best_bound[0], lb)
            ctx.lower_bound = best_bound[0]

        # up to the first feasible robot: bounded best-first, the order of Algorithm 1
        while frontier[0] and ctx.best is None:
            publish()
            ev = frontier[0].step()
            publish()
            yield ev
        if ctx.best is None:
            return
        queue, centre, edits = [], None, 1
        share = {"neighbours": 1, "frontier": self.frontier_share, "sweep": self.sweep_share}
        turns = [p for p in self.improve for _ in range(share[p])]
        available = {"neighbours": lambda: bool(queue), "frontier": lambda: bool(frontier[0]),
                     "sweep": lambda: sweep is not None and bool(sweep.heap)}
        for turn in itertools.cycle(range(len(turns))):
            c_star = ctx.best.cost
            publish()
            if ctx.lower_bound >= c_star - TOL:
                return  # proven: nothing cheaper can be feasible
            if centre is not ctx.best:
                centre, edits = ctx.best, 1
                if "neighbours" in self.improve:
                    queue = rank(ctx, neighbours(centre.arrangement, pruner, ctx, 1))[::-1]  # best last
                    ctx.stats["neighbourhoods"] += 1
                if self.restart and "frontier" in self.improve:
                    # dives order every open set; the probe is the first one's
                    frontier[0] = self._frontier(ctx, pruner, True, counts, probe=self._asks(ctx, "dives"))
                    ctx.stats["restarts"] += 1
            while queue and (queue[-1] in ctx.cache or ctx.task.cost(queue[-1]) >= c_star - TOL):
                queue.pop()
            if not queue and edits == 1 and "neighbours" in self.improve:
                edits = 2  # the single edits failed: try the pairs
                queue = rank(ctx, neighbours(centre.arrangement, pruner, ctx, 2))[::-1]
                continue
            if not any(available[p]() for p in self.improve):
                return  # every source is exhausted
            part = turns[turn]
            if not available[part]():
                continue
            ev = None
            if part == "neighbours":
                ev = ctx.evaluate(queue[-1], verdict=True)
                queue.pop()
            elif part == "frontier":
                while frontier[0] and ev is None:
                    ev = frontier[0].step()
                    if ev is None:
                        publish()
                        yield None
            else:
                ev = sweep.step()
            publish()
            yield ev


@hookimpl
def modsyn_searchers():
    return [BestFirst, Anytime]

