#!/bin/bash
# devb.sh WEIGHTS TAG: handmade-dev-b's 30 seed-99 tasks, dives, 300 evaluations (60 s at most), code of main
cd REPO && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
python bench/dev_kits.py "$1" --kit bench/dev_catalogues/handmade-dev-b.json --count 30 --evaluations 300 --seconds 60 --searches dives > OUT/$2.txt 2>&1
