#!/bin/bash
# session 8: the universal network with static-load inputs, validated under dives
cd /work/exp-statics && . /work/main/.venv/bin/activate
export PYTHONPATH=/work/exp-statics OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 95 --seed 0 --out /work/runs/s8/uni-statics --option kinematics=true --option reach=true --option statics=true --option combine=min --option validation_count=10 --option kits_per_batch=16 --option validation_dives=true "$@"
