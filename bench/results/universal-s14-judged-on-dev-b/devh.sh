#!/bin/bash
# devh.sh WEIGHTS TAG: hebi-11 and hebi-16-torque, 30 seed-99 tasks each, dives, 300 evaluations (60 s at most)
cd REPO && . .venv/bin/activate
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
python bench/dev_kits.py "$1" --kit hebi-16-torque --kit hebi-11 --count 30 --evaluations 300 --seconds 60 --searches dives > OUT/$2-hebi.txt 2>&1
