"""Scaling study: how the time to a first feasible robot grows with targets per task and with module types.

    python bench/scaling.py [--sets hebi-11,hebi-16-torque,synthetic-30-torque] [--targets 1,5,10,20]
                            [--methods best-first+dqn,genetic,best-first+ha-nlp,best-first+none]
                            [--count 10] [--seed 11] [--budget 20] [--workers 2] [--out bench/results/scaling]

Every (catalogue, targets) pair is one ordinary `modsyn bench` directory, OUT/SET/targets-K (its own runs.csv,
table.md and plots; resumable), with the runs ending at their first feasible robot (`--stop-at-first`): here only
the time to first is studied, and what a run would do after it is wasted machine time. For a given K every catalogue
gets the same task files (the same seed). The summary, OUT/scaling.md, OUT/scaling.csv and OUT/scaling.png, is
rebuilt from those directories' runs alone.

Time to first is summarised by the median and quartiles over all task sets, a set not solved within the budget
counting as longer than the budget; a statistic that falls on such a set is shown as "> budget".
"""
from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys
from pathlib import Path

import numpy as np

from modsyn.bench import generate_sets, load_runs, run_benchmark, run_rows, split_list
from modsyn.files import atomic_write
from modsyn.registry import registry
from modsyn.search import Budget

SETS = "hebi-11,hebi-16-torque,synthetic-30-torque"
TARGETS = "1,5,10,20"
METHODS = "best-first+dqn,genetic,best-first+ha-nlp,best-first+none"
COLUMNS = ["set", "module_types", "targets", "method", "runs", "found", "first_seconds_q1", "first_seconds_median",
           "first_seconds_q3", "first_evaluations_median", "budget_seconds"]


def config_dir(out: Path, set_name: str, k: int) -> Path:
    return out / set_name / f"targets-{k}"


def run_all(out: Path, sets, targets, methods, count, seed, budget, workers, progress=True, reg=None) -> None:
    reg = reg or registry()
    for set_name in sets:
        for k in targets:
            d = config_dir(out, set_name, k)
            print(f"== {set_name}, {k} targets per task -> {d}", file=sys.stderr)
            files = generate_sets(d, seed, count, k)
            run_benchmark(d, files, [set_name], methods, Budget(budget, first=True), seed=0, workers=workers,
                          progress=progress, registry=reg)


def _quantile(times: list[float], q: float) -> float:
    """An observed value (no interpolation), so that unsolved sets, +inf, give inf: beyond the budget."""
    return float(np.quantile(times, q, method="inverted_cdf"))


def _count(v: float):
    return v if math.isinf(v) else int(v)


def summarise(out: Path, reg=None) -> list[dict]:
    reg = reg or registry()
    rows = []
    for set_dir in sorted(p for p in out.iterdir() if p.is_dir()):
        n_types = len(reg.module_set(set_dir.name))
        for cfg in sorted(set_dir.glob("targets-*"), key=lambda p: int(p.name.split("-")[1])):
            records = load_runs(cfg)
            if not records:
                continue
            budget_s = records[0]["budget"]["seconds"]
            by_method: dict[str, list] = {}
            for r in run_rows(records):
                by_method.setdefault(r["method"], []).append(r)
            for method, rs in by_method.items():
                t = [r["first_seconds"] if r["found"] else math.inf for r in rs]
                ev = [r["first_evaluations"] if r["found"] else math.inf for r in rs]
                rows.append({"set": set_dir.name, "module_types": n_types, "targets": int(cfg.name.split("-")[1]),
                             "method": method, "runs": len(rs), "found": sum(r["found"] for r in rs),
                             "first_seconds_q1": _quantile(t, 0.25), "first_seconds_median": _quantile(t, 0.5),
                             "first_seconds_q3": _quantile(t, 0.75),
                             "first_evaluations_median": _count(_quantile(ev, 0.5)),
                             "budget_seconds": budget_s})
    return rows


def _cell(v, digits=2, budget=None) -> str:
    if v is None:
        return "-"
    if math.isinf(v):
        return f"> {budget:g}" if budget else "-"
    return f"{v:.{digits}f}"


def write_summary(out: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow(["inf" if isinstance(r[c], float) and math.isinf(r[c]) else r[c] for c in COLUMNS])
    atomic_write(out / "scaling.csv", buf.getvalue())
    methods = list(dict.fromkeys(r["method"] for r in rows))
    lines = ["# Scaling: time to first feasible robot", "",
             "Median (quartiles) seconds to the first feasible robot over the task sets of each configuration; a "
             "set not solved within the budget counts as longer than it. Rebuilt by `python bench/scaling.py`.", ""]
    for method in methods:
        lines += [f"## {method}", "", "| catalogue (types) | targets | found | time to first: median (s) | "
                  "quartiles (s) | evaluations to first, median |", "|---|---:|---:|---:|---:|---:|"]
        for r in (r for r in rows if r["method"] == method):
            b = r["budget_seconds"]
            lines.append(f"| {r['set']} ({r['module_types']}) | {r['targets']} | {r['found']}/{r['runs']} | "
                         f"{_cell(r['first_seconds_median'], 2, b)} | {_cell(r['first_seconds_q1'], 2, b)} - "
                         f"{_cell(r['first_seconds_q3'], 2, b)} | "
                         f"{_cell(r['first_evaluations_median'], 0)} |")
        lines.append("")
    atomic_write(out / "scaling.md", "\n".join(lines))
    plot(out / "scaling.png", rows)


def plot(path: Path, rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sets = list(dict.fromkeys(r["set"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    colors = {m: plt.get_cmap("tab10")(i) for i, m in enumerate(methods)}
    fig, axes = plt.subplots(1, len(sets) + 1, figsize=(4.2 * (len(sets) + 1), 3.8), squeeze=False)
    budget = max(r["budget_seconds"] or 0 for r in rows) or None

    def draw(ax, xs_rows, xkey):
        for m in methods:
            pts = sorted((r for r in xs_rows if r["method"] == m), key=lambda r: r[xkey])
            pts = [r for r in pts if not math.isinf(r["first_seconds_median"])]
            if not pts:
                continue
            x = np.array([r[xkey] for r in pts], float)
            med = np.array([r["first_seconds_median"] for r in pts])
            lo = np.array([r["first_seconds_q1"] for r in pts])
            # a q3 beyond the budget is drawn to it (a first found by the evaluation under way at the deadline
            # may end just after it)
            hi = np.array([r["first_seconds_q3"] if not math.isinf(r["first_seconds_q3"])
                           else max(r["first_seconds_median"], budget or 0) for r in pts])
            ax.errorbar(x, med, yerr=[med - lo, hi - med], color=colors[m], marker="o", capsize=3, label=m)
        if budget:
            ax.axhline(budget, color="0.6", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)

    for ax, s in zip(axes[0], sets):
        draw(ax, [r for r in rows if r["set"] == s], "targets")
        n_types = next(r["module_types"] for r in rows if r["set"] == s)
        ax.set(title=f"{s} ({n_types} types)", xlabel="targets per task", ylabel="time to first (s)")
    ax = axes[0][-1]
    draw(ax, [r for r in rows if r["targets"] == 10], "module_types")
    ax.set(title="10 targets per task", xlabel="module types in the catalogue", ylabel="time to first (s)")
    legend = {}
    for ax in axes[0]:
        for h, label in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(label, h)
    fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=len(methods), fontsize=8, frameon=False)
    fig.suptitle("Time to first feasible robot: median, quartile bars (dashed: budget; a median beyond it is "
                 "not drawn)", fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, buf.getvalue())


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sets", default=SETS)
    p.add_argument("--targets", default=TARGETS)
    p.add_argument("--methods", default=METHODS)
    p.add_argument("--count", type=int, default=10, help="task sets per configuration")
    p.add_argument("--seed", type=int, default=11, help="task generation seed")
    p.add_argument("--budget", type=float, default=20.0, help="search seconds per run at most")
    p.add_argument("--workers", type=int, default=os.cpu_count())
    p.add_argument("--out", type=Path, default=Path("bench/results/scaling"))
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--summary-only", action="store_true", help="rebuild the summary from the runs already there")
    a = p.parse_args(argv)
    reg = registry()
    if not a.summary_only:
        run_all(a.out, split_list([a.sets]), [int(k) for k in split_list([a.targets])], split_list([a.methods]),
                a.count, a.seed, a.budget, a.workers, not a.no_progress, reg)
    rows = summarise(a.out, reg)
    write_summary(a.out, rows)
    print((a.out / "scaling.md").read_text())


if __name__ == "__main__":
    main()
