#!/bin/bash
# session 16: the own network and a warm start's kept checkpoint on the 50 protocol sets (seed 7), 20 s, first robot, one worker; bench.sh SET RUN OUT
cd /work/main && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 PYTHONPATH=/work/runs/wt-s16b
exec modsyn bench --set "$1" --generate 7 50 --budget 20 --stop-at-first --methods "best-first+dqn,best-first+dqn[weights=$2/best.pt]" --workers 1 --out "$3"
