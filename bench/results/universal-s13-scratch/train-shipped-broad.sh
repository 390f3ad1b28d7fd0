#!/bin/bash
# session 13, code of commit a69c8c3: the shipped universal network (session 11) fine-tuned with session 11's options and broad mounts and brackets (kit_broad=0.5)
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 60 --seed 6 --init universal --out RUN --option combine=min --option kits_per_batch=16 --option learning_rate=0.00025 --option temperature_start=0.1 --option random_robots_start=0.3 --option validation_count=10 --option cost_cap=0.75 --option kit_pedestals=0.5 --option kit_torque_share=0.5 --option kit_broad=0.5 "$@"
