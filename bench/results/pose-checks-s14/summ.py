"""Summarise bench runs.csv files: per (set, method) found, median/mean evaluations to first, mean time to first;
with several files, the same for each. Usage: summ.py RUNS.csv [RUNS.csv ...]"""
import csv, sys, statistics as st
for path in sys.argv[1:]:
    rows = list(csv.DictReader(open(path)))
    keys = sorted({(r["set"], r["method"]) for r in rows})
    print(path)
    for k in keys:
        rs = [r for r in rows if (r["set"], r["method"]) == k]
        f = [r for r in rs if r["found"] == "true"]
        ev = [int(r["first_evaluations"]) for r in f]
        t = [float(r["first_seconds"]) for r in f]
        missed = [r["task"] for r in rs if r["found"] != "true"]
        print(f"  {k[0].split('/')[-1]:28s} {k[1]:40s} {len(f)}/{len(rs)} median {st.median(ev) if ev else '-'} "
              f"mean {st.mean(ev) if ev else 0:.2f} time {st.mean(t) if t else 0:.2f} missed {' '.join(m[-3:] for m in missed)}")
