#!/bin/bash
# session 16, code of 0675c7c: training from scratch on one catalogue with the shipped own network's options (30 min, lr 5e-4, validate every 5000), validated on the warm runs' validation tasks; scratch.sh SET VALIDATION_COUNT OUT
cd /work/main && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 PYTHONPATH=/work/runs/wt-s16
exec modsyn train --set "$1" --minutes 30 --seed 0 --option validate_every=5000 --option validation_count="$2" --option learning_rate=0.0005 --out "$3"
