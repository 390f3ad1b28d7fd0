#!/bin/bash
# devr.sh WEIGHTS TAG: 30 random development kits (seed-99 stream), dives, 300 evaluations (60 s at most), code of main
cd REPO && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
python bench/dev_kits.py "$1" --count 30 --evaluations 300 --seconds 60 --searches dives > OUT/$2-random.txt 2>&1
