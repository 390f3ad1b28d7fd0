"""Found, median evaluations, mean time to first, and the time ratio on the sets both found, per catalogue:
python ratio.py METHOD_RUNS.csv GENETIC_RUNS.csv"""
import csv
import statistics
import sys
from collections import defaultdict


def load(path):
    runs = defaultdict(dict)
    for r in csv.DictReader(open(path)):
        runs[r["set"].split("/")[-1]][r["task"]] = r
    return runs


method, genetic = load(sys.argv[1]), load(sys.argv[2])
for kit, u in method.items():
    g = genetic[kit]
    for name, d in (("method", u), ("genetic", g)):
        f = [r for r in d.values() if r["found"] == "true"]
        print(f"{kit} {name}: found {len(f)}/{len(d)}, median evaluations "
              f"{statistics.median(int(r['first_evaluations']) for r in f)}, mean time to first "
              f"{statistics.mean(float(r['first_seconds']) for r in f):.3f} s")
    both = [t for t in u if u[t]["found"] == "true" and g[t]["found"] == "true"]
    mu = statistics.mean(float(u[t]["first_seconds"]) for t in both)
    mg = statistics.mean(float(g[t]["first_seconds"]) for t in both)
    print(f"  on the {len(both)} sets both found: {mu:.3f} s against {mg:.3f} s, ratio {mu / mg:.3f}; only the method: "
          f"{[t for t in u if u[t]['found'] == 'true' and g[t]['found'] != 'true']}, only genetic: "
          f"{[t for t in u if u[t]['found'] != 'true' and g[t]['found'] == 'true']}")
