"""Which protocol task sets no robot of a catalogue can do, by the tool check (modsyn.tool_check), and how long the
proofs take.

    python bench/proven_infeasible.py --generate 7 50 --set hebi-11 --set bench/catalogues/handmade-6dof.json

Prints one line per catalogue: the sets every end-effector is proven unable to do (with the target and obstacles of
the first proof), and the mean time of the check per set (2-core machines: state yours beside the figure); then how
many (holder, end-effector) pairs the check proves unable to do a set, over all sets, and the mean time of proving
every pair of a set (a search pays it only for the pairs it meets).
"""
from __future__ import annotations

import time

import click
import numpy as np

from modsyn.bounds import Pruner
from modsyn.registry import registry
from modsyn.task import random_task


@click.command()
@click.option("--generate", nargs=2, type=int, default=(7, 50), show_default=True, help="SEED COUNT protocol sets")
@click.option("--set", "sets", multiple=True, required=True, help="catalogue name or file, repeatable")
def main(generate, sets):
    seed, count = generate
    reg = registry()
    for name in sets:
        ms = reg.module_set(name)
        rng = np.random.default_rng(seed)  # the same stream as `modsyn bench --generate SEED COUNT`
        proven, seconds, pair_seconds, held, pairs = [], 0.0, 0.0, 0, 0
        holders = [(int(h), int(j)) for j in np.flatnonzero(ms.is_end_effector)
                   for h in np.flatnonzero(ms.follows[:, j])]
        for i in range(count):
            task = random_task(rng, name=f"seed{seed}-set{i:03d}")
            t0 = time.perf_counter()
            proofs = Pruner(task, ms).unreachable()
            seconds += time.perf_counter() - t0
            if proofs:
                proven.append(f"set-{i:03d} ({proofs[0].message()})")
            pruner = Pruner(task, ms)
            t0 = time.perf_counter()
            held += sum(pruner.held_blocked(h, j) is not None for h, j in holders)
            pair_seconds += time.perf_counter() - t0
            pairs += len(holders)
        click.echo(f"{ms.name}: {len(proven)}/{count} proven infeasible, {1000 * seconds / count:.1f} ms a set"
                   + "".join(f"\n  {p}" for p in proven)
                   + f"\n  held end-effectors: {held} of {pairs} (holder, end-effector, set) proven blocked, "
                     f"{1000 * pair_seconds / count:.1f} ms a set for all {len(holders)} pairs")


if __name__ == "__main__":
    main()
