"""Development kits: where search choices for the universal network are made, never on the benchmark's kits.

10 random kits of a stream that no training run and no benchmark draws (`random_kit(default_rng([99, 1]))`), one
protocol task each (`random_task(default_rng(99), 10 targets, up to 10 voxels)`), first robot, 20 s per run (and at
most --evaluations). Prints found, median and mean evaluations to first, mean time to first, per search.

    python bench/dev_kits.py WEIGHTS [--count 10] [--evaluations N] [--searches algorithm1,probe,dives,genetic]
                                     [--cost-share 1] [--explore K] [--kit FILE ...] [--ik-option KEY=VALUE ...]

`--kit FILE` (repeatable) searches those catalogues instead, --count tasks each (same task stream): kits of other
kinds than the generator's (imported from HRDF or Timor files, written by hand) that no benchmark uses, because 60
kits of the generator's one stream did not tell apart two networks that differ by 9 sets on a held-out kit.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from modsyn.evaluation import EvaluatorStack, default_evaluators
from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn.synthetic import random_kit
from modsyn.task import random_task

SEARCHES = {  # name: (searcher, its options, uses the heuristic)
    "algorithm1": ("best-first", {"probe": False, "dives": False}, True),
    "probe": ("best-first", {"probe": True, "dives": False}, True),
    "dives": ("best-first", {"dives": True}, True),
    "anytime": ("anytime", {}, True),
    "genetic": ("genetic", {}, False),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("weights")
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--evaluations", type=int, default=None)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--searches", default="algorithm1,dives")
    ap.add_argument("--cost-share", type=float, default=1.0, help="the dqn heuristic's cost_share")
    ap.add_argument("--explore", type=int, default=0, help="the best-first searches' explore option")
    ap.add_argument("--ik-option", action="append", default=[], metavar="KEY=VALUE",
                    help="an option of the casadi-ik evaluator (repeatable), e.g. restarts=32")
    ap.add_argument("--kit", action="append", default=[], help="a catalogue (file or installed name) to search instead "
                                                               "(repeatable)")
    args = ap.parse_args()
    reg = registry()
    kits_rng, tasks_rng = np.random.default_rng([99, 1]), np.random.default_rng(99)
    if args.kit:
        kits = [reg.module_set(name) for name in args.kit for _ in range(args.count)]  # a file, or an installed name
    else:
        kits = [random_kit(kits_rng, f"dev-kit-{i}") for i in range(args.count)]
    tasks = [random_task(tasks_rng, 10, 10, name=f"dev-{i}") for i in range(len(kits))]
    ik_options = reg.options("evaluators", "casadi-ik", dict(kv.split("=", 1) for kv in args.ik_option), text=True)
    heuristic = reg.heuristic("dqn", weights=args.weights, cost_share=args.cost_share)
    for name in args.searches.split(","):
        searcher, options, guided = SEARCHES[name]
        if searcher in ("best-first", "anytime"):
            options = {**options, "explore": args.explore}
        found, t0, per_kit = [], time.perf_counter(), {}
        for ms, task in zip(kits, tasks):
            stack = EvaluatorStack([reg.evaluator(e, **(ik_options if e == "casadi-ik" else {}))
                                    for e in default_evaluators(ms, task)])
            r = search(task, ms, reg.searcher(searcher, **options), stack, heuristic if guided else None,
                       Budget(args.seconds, args.evaluations, True))
            if r.first_feasible:
                found.append((r.first_feasible.evaluations, r.first_feasible.seconds))
            per_kit.setdefault(ms.name, []).append(r.first_feasible.evaluations if r.first_feasible else None)
        if args.kit:
            for kit, firsts in per_kit.items():
                print(f"  {kit}: evaluations to first {' '.join('-' if e is None else str(e) for e in firsts)}")
        else:  # a kit per task
            print(f"  evaluations to first {' '.join('-' if e is None else str(e) for (e,) in per_kit.values())}")
        ev = [e for e, _ in found]
        print(f"{name}: found {len(found)}/{len(kits)}, evaluations to first median "
              f"{statistics.median(ev) if ev else '-'} mean {statistics.mean(ev) if ev else '-'}, time to first mean "
              f"{statistics.mean(s for _, s in found) if found else '-'} s, wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
