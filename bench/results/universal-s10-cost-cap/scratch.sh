#!/bin/bash
# session 10, code of commit 7ce2a9b: a universal network from scratch with session 8 options and cost_cap=0.75 (run beside finetune.sh)
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 90 --seed 0 --out RUN --option kinematics=true --option reach=true --option statics=true --option combine=min --option validation_count=10 --option kits_per_batch=16 --option validation_dives=true --option cost_cap=0.75 "$@"
