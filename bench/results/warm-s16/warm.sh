#!/bin/bash
# session 16, code of commit e2f77db (checkpoint choice on evidence): warm start of the shipped universal network on one catalogue, session 12's options (as session 15's warm.sh); warm.sh SET VALIDATION_COUNT OUT
cd /work/main && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 PYTHONPATH=/work/runs/wt-s16b
exec modsyn train --set "$1" --init universal --minutes 12 --seed 3 --option validate_every=4000 --option validation_count="$2" --option learning_rate=0.0001 --option keep_validated=true --out "$3"
