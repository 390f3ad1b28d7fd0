"""The report of a benchmark directory, rebuilt from its run files alone: `runs.csv` (one row per run), `table.md`
(the paper's Table 1 statistics beside the paper's own rows) and the plots."""
from __future__ import annotations

import csv
import io
import json
import statistics
from pathlib import Path

from ..files import atomic_write
from .plan import BASELINE, budget_text, method_order
from .store import Warn, warn_stderr, load_runs

PAPER_LABEL = "paper (i5 + GTX 1050, 5 min budget)"
# Table 1 of the paper: minutes to first (mean, std), evaluations to first, cost of first, best cost, not found of 50.
# Its best-first column is Ha et al.'s heuristic, which is `ha-nlp` here. The 11-module DQN's std (0.14) is in the
# Chinese half of the seed only; the English extraction of the table lost that column.
PAPER = {
    "hebi-11": {
        "best-first+dqn": (0.26, 0.14, 10.31, 0.57, 0.52, 1),
        "best-first+ha-nlp": (3.04, 1.00, 29.03, 0.59, 0.58, 16),
        "genetic": (0.64, 0.69, 138.12, 0.62, 0.53, 1),
    },
    "hebi-16-torque": {
        "best-first+dqn": (0.20, 0.38, 39.76, 0.63, 0.60, 1),
        "genetic": (3.08, 1.69, 311.41, 0.64, 0.63, 28),
    },
}
PAPER_SETS = 50
CSV_COLUMNS = ["set", "method", "task", "found", "first_seconds", "first_evaluations", "first_cost", "best_cost",
               "evaluations", "seconds", "stopped_by", "proven_infeasible"]
TABLE_HEADER = ["method", "time to first, mean (s)", "std (s)", "mean (min)", "std (min)", "evaluations to first",
                "cost of first", "best cost at end", "none found", "time / DQN", "evaluations / DQN"]


def run_rows(records: list[dict]) -> list[dict]:
    """One row of runs.csv per run record, sorted by set, method (the protocol's order) and task."""
    rows = []
    for r in records:
        first, best = r.get("first"), r.get("best")
        rows.append({"set": r["set"], "method": r["method"], "task": r["task"], "found": bool(r["found"]),
                     "first_seconds": first and first["seconds"], "first_evaluations": first and first["evaluations"],
                     "first_cost": first and first["cost"], "best_cost": best and best["cost"],
                     "evaluations": r["evaluations"], "seconds": r["seconds"], "stopped_by": r["stopped_by"],
                     "proven_infeasible": bool(r.get("proven_infeasible"))})
    rows.sort(key=lambda x: (x["set"], method_order(x["method"]), x["task"]))
    return rows


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for row in rows:
        cells = []
        for c in CSV_COLUMNS:
            v = row[c]
            # floats by repr, so that the CSV holds exactly what the run file does
            cells.append("" if v is None else ("true" if v else "false") if isinstance(v, bool) else
                         repr(float(v)) if isinstance(v, float) else str(v))
        w.writerow(cells)
    return buf.getvalue()


# -- statistics ------------------------------------------------------------------------------------------------------
def _mean(xs):
    return statistics.fmean(xs) if xs else None


def _std(xs):
    return statistics.stdev(xs) if len(xs) >= 2 else None


def method_stats(rows: list[dict]) -> dict:
    """Table 1's figures for the runs of one method on one module set: means over the task sets found."""
    found = [r for r in rows if r["found"]]
    t = [r["first_seconds"] for r in found]
    return {"runs": len(rows), "found": len(found), "not_found": len(rows) - len(found),
            "proven_infeasible": sum(1 for r in rows if r.get("proven_infeasible")),
            "first_seconds_mean": _mean(t), "first_seconds_std": _std(t),
            "first_evaluations_mean": _mean([r["first_evaluations"] for r in found]),
            "first_cost_mean": _mean([r["first_cost"] for r in found]),
            "best_cost_mean": _mean([r["best_cost"] for r in found])}


def _ratio(a, b):
    return None if a is None or not b else a / b


def _add_ratios(stats: dict[str, dict]) -> dict[str, dict]:
    base = stats.get(BASELINE)
    for s in stats.values():
        s["time_ratio"] = _ratio(s["first_seconds_mean"], base and base["first_seconds_mean"])
        s["evaluations_ratio"] = _ratio(s["first_evaluations_mean"], base and base["first_evaluations_mean"])
    return stats


def set_stats(rows: list[dict]) -> dict[str, dict]:
    """method_stats per method of one module set, with ratios to best-first+dqn."""
    by_method: dict[str, list] = {}
    for r in rows:
        by_method.setdefault(r["method"], []).append(r)
    return _add_ratios({m: method_stats(rs) for m, rs in sorted(by_method.items(),
                                                                key=lambda kv: method_order(kv[0]))})


def paper_stats(set_name: str) -> dict[str, dict]:
    """The paper's Table 1 rows for a module set, in the form of set_stats (seconds, not minutes)."""
    out = {}
    for m, (t_min, sd_min, ev, c1, cb, nf) in PAPER.get(set_name, {}).items():
        out[m] = {"runs": PAPER_SETS, "found": PAPER_SETS - nf, "not_found": nf, "first_seconds_mean": t_min * 60,
                  "first_seconds_std": sd_min * 60, "first_evaluations_mean": ev, "first_cost_mean": c1,
                  "best_cost_mean": cb}
    return _add_ratios(out)


# -- table.md --------------------------------------------------------------------------------------------------------
def _fmt(v, digits):
    return "-" if v is None else f"{v:.{digits}f}"


def table_cells(method: str, s: dict) -> list[str]:
    t, sd = s["first_seconds_mean"], s["first_seconds_std"]
    proven = f" ({s['proven_infeasible']} proven infeasible)" if s.get("proven_infeasible") else ""
    return [method, _fmt(t, 2), _fmt(sd, 2), _fmt(t and t / 60, 3), _fmt(sd and sd / 60, 3),
            _fmt(s["first_evaluations_mean"], 2), _fmt(s["first_cost_mean"], 3), _fmt(s["best_cost_mean"], 3),
            f"{s['not_found']}/{s['runs']}{proven}", _fmt(s["time_ratio"], 2), _fmt(s["evaluations_ratio"], 2)]


ANYTIME_TEXT = ("`anytime.md` (and `anytime.csv`, one row per module set and method): the best cost at the "
                "checkpoints 1, 2, 5, 10, 20, 60 s (median and quartiles over all task sets, one with no robot yet "
                "counting as worse than any), the optimality gap at the end, the time to gap 0, the comparison "
                "with genetic per task set, and how many runs end at the known optimum and how soon.")
PLOTS_TEXT = [
    "- `anytime.png`: best feasible cost found so far against search time, per method: the median (line) and "
    "interquartile range (band) over all task sets, a task set with no robot yet counting as worse than any (as in "
    "`anytime.md`): the line is missing where the median is undefined, and a band reaching past the top of the "
    "panel has an undefined upper quartile. The dotted verticals are the checkpoints of `anytime.md`; the lower "
    "panels show the fraction of task sets with a feasible robot. Each run's curve is a step function of its "
    "history of improvements and stays at its last value once the run has stopped.",
    "- `time_to_first.png`: time and evaluations to the first feasible robot, per method, over the task sets found "
    "(box: quartiles, whiskers 1.5 IQR, points: task sets); the x labels count those not found."]


def table_md(records: list[dict], rows: list[dict]) -> str:
    budgets = sorted({json.dumps(r["budget"], sort_keys=True) for r in records})
    machines = sorted({(m["host"], m["cpus"], m["processor"], m["platform_processor"], m["gpu"])
                       for m in (r["machine"] for r in records)})
    executors = sorted({r.get("executor", "?") for r in records})
    seeds = sorted({r["seed"] for r in records})
    lines = ["# Benchmark (paper Table 1)", ""]
    lines.append(f"- Budget: {'; '.join(budget_text(json.loads(b)) for b in budgets)}, the same for every method "
                 f"and task set (the paper: 5 minutes).")
    for host, cpus, proc, raw, gpu in machines:
        gpu_text = "no GPU" if gpu == "none" else "a GPU present but unused (modsyn runs the DQN on the CPU)"
        lines.append(f"- Machine: {host}, {cpus} cores, {gpu_text}; processor {proc} "
                     f"(`platform.processor()`: {raw!r}).")
    options = sorted({json.dumps(r.get("evaluator_options", {}), sort_keys=True) for r in records})
    given = "; ".join(", ".join(f"{k}={v}" for k, v in json.loads(o).items()) for o in options if o != "{}")
    lines.append(f"- Runs: {', '.join(executors)}, one run per process at a time, one thread each (torch, BLAS); "
                 f"search seed {', '.join(map(str, seeds))}"
                 + (f"; evaluator options {given}" if given else "") + ".")
    lines += ["- Figures are means over the task sets where the method found a feasible robot, as in the paper; "
              "std is the sample standard deviation (n - 1) over the same sets; \"none found\" counts the task sets "
              "with no feasible robot within the budget, and of those the ones proven to have none (a necessary "
              "check no robot of the catalogue passes, before any evaluation, or every arrangement ruled out). Time "
              "is search time (from the start of `search()`; worker start-up and an untimed warm-up of each worker "
              "are excluded); evaluations count complete robots evaluated up to and including the first feasible "
              "one. Ratios are to best-first+dqn on this machine; "
              f"in the paper rows, to the paper's DQN. Rows marked \"{PAPER_LABEL}\" are the paper's Table 1.", ""]
    by_set: dict[str, list] = {}
    for r in rows:
        by_set.setdefault(r["set"], []).append(r)
    for set_name, set_rows in sorted(by_set.items()):
        n_tasks = len({r["task"] for r in set_rows})
        lines += [f"## {set_name} ({n_tasks} task sets)", ""]
        lines.append("| " + " | ".join(TABLE_HEADER) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(TABLE_HEADER) - 1)) + "|")
        stats = set_stats(set_rows)
        for m, s in stats.items():
            lines.append("| " + " | ".join(table_cells(m, s)) + " |")
        for m, s in paper_stats(set_name).items():
            lines.append("| " + " | ".join(table_cells(f"{m} — {PAPER_LABEL}", s)) + " |")
        lines.append("")
        if BASELINE not in stats:
            lines += [f"{BASELINE} was not run on {set_name}, so its rows have no ratios.", ""]
        elif not stats[BASELINE]["found"]:
            lines += [f"{BASELINE} found no feasible robot on {set_name}, so its rows have no ratios.", ""]
    lines += ["## Anytime", "", ANYTIME_TEXT, ""]
    lines += ["## Plots", "", *PLOTS_TEXT, ""]
    return "\n".join(lines)


def build_report(out: str | Path, warn: Warn | None = warn_stderr) -> dict:
    """runs.csv, table.md and the plots, from the run files in OUT/runs alone; returns their paths by kind."""
    from .anytime import write_anytime
    from .plots import plot_anytime, plot_first
    out = Path(out)
    records = load_runs(out, warn)
    rows = run_rows(records)
    atomic_write(out / "runs.csv", csv_text(rows))
    paths = {"csv": out / "runs.csv"}
    if records:
        atomic_write(out / "table.md", table_md(records, rows) + "\n")
        plot_anytime(records, out / "anytime.png")
        plot_first(records, out / "time_to_first.png")
        paths.update(table=out / "table.md", anytime=out / "anytime.png", first=out / "time_to_first.png")
        paths.update(write_anytime(out, records, warn))
    return paths
