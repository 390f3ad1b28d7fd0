#!/bin/bash
# session 13, code of commit 92681a8 for the first 62 minutes, then of a69c8c3 resumed with kit_broad=0.5 (--resume): the universal network from scratch with every input form (kinematics, reach, statics, clearance) and session 11's options, 20 % near-surface targets
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 125 --seed 13 --out RUN --option kinematics=true --option reach=true --option statics=true --option clearance=true --option near_surface=0.2 --option combine=min --option kits_per_batch=16 --option validation_count=10 --option validation_dives=true --option cost_cap=0.75 --option kit_pedestals=0.5 --option kit_torque_share=0.5 --option kit_broad=0.5 "$@"
