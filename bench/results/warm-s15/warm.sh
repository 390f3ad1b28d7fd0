#!/bin/bash
# session 15, code of commit 8b407a7 (tool check, second IK round): warm start of the shipped universal network on one catalogue, session 12's options; warm.sh SET VALIDATION_COUNT OUT
cd /work/main && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --set "$1" --init universal --minutes 12 --seed 3 --option validate_every=4000 --option validation_count="$2" --option learning_rate=0.0001 --out "$3"
