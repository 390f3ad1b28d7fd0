"""The workcell benchmark (BENCHMARKS.md, "Workcells"): every family, both catalogues, best-first + dqn vs genetic.

    python bench/workcells.py [--count 50] [--budget 20] [--families shelf,table,...] [--sets hebi-11,...] [--root DIR]

For each catalogue and family: `modsyn tasks generate --workcell FAMILY --set CAT --seed 7 --count N --targets 10`
into ROOT/CAT/FAMILY/tasks (ROOT: bench/results/workcells unless --root; skipped when present: the same seed writes
the same files), then `modsyn bench --sets that --stop-at-first` (resumes where runs exist). Last, ROOT/table.md sums
up every family's runs.csv: sets found, evaluations and seconds to first, the first robot's cost, and each method's mean time to first over the baseline's (genetic).
"""
from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parent / "results" / "workcells"
FAMILIES = ("shelf", "table", "bins", "wall", "random-boxes")
SETS = ("hebi-11", "hebi-16-torque")
METHODS = ("best-first+dqn", "genetic")
SEED = 7


def run(cmd: list[str]) -> None:
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def summary(root: Path = ROOT, baseline: str = "genetic") -> str:
    """One row per catalogue, family and method; the last column is the method's mean time to first over the
    baseline's in the same run (the issue's bar: <= 0.25)."""
    head = ["set", "family", "method", "found", "evaluations to first, median", "mean", "time to first, median (s)",
            "mean (s)", "cost of first, mean", f"mean time / {baseline}'s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for ms in SETS:
        for family in FAMILIES:
            path = root / ms / family / "runs.csv"
            if not path.exists():
                continue
            rows = list(csv.DictReader(path.open()))
            methods = sorted(dict.fromkeys(r["method"] for r in rows), key=lambda m: m != baseline)
            means = {}
            for method in methods:
                found = [r for r in rows if r["method"] == method and r["found"] == "true"]
                runs = [r for r in rows if r["method"] == method]
                ev = [float(r["first_evaluations"]) for r in found]
                sec = [float(r["first_seconds"]) for r in found]
                means[method] = statistics.mean(sec) if sec else float("nan")
                cells = [ms, family, method, f"{len(found)}/{len(runs)}"]
                cost = [float(r["first_cost"]) for r in found]
                cells += [f"{statistics.median(ev):g}", f"{statistics.mean(ev):.2f}", f"{statistics.median(sec):.2f}",
                          f"{statistics.mean(sec):.2f}", f"{statistics.mean(cost):.3f}"] if found else ["-"] * 5
                cells.append("" if method == baseline or baseline not in means else
                             f"{means[method] / means[baseline]:.2f}")
                lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--budget", type=float, default=20.0)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--root", type=Path, default=ROOT, help="where the tasks, runs and table go")
    ap.add_argument("--methods", default=",".join(METHODS), help="bench methods")
    ap.add_argument("--baseline", default="genetic", help="the method the summary's time ratios are to")
    args = ap.parse_args(argv)
    modsyn = str(Path(sys.executable).with_name("modsyn"))
    for ms in args.sets.split(","):
        for family in args.families.split(","):
            out = args.root / ms / family
            tasks = out / "tasks"
            if not tasks.exists():
                run([modsyn, "tasks", "generate", "--workcell", family, "--set", ms, "--seed", str(SEED),
                     "--count", str(args.count), "--targets", "10", str(tasks)])
            run([modsyn, "bench", "--set", ms, "--sets", str(tasks), "--budget", str(args.budget), "--stop-at-first",
                 "--methods", args.methods, "--workers", str(args.workers), "--no-progress", "--out", str(out)])
    (args.root / "table.md").write_text(summary(args.root, args.baseline))
    print((args.root / "table.md").read_text())


if __name__ == "__main__":
    main()
