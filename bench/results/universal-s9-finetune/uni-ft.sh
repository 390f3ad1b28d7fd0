#!/bin/bash
# session 9: the shipped universal network fine-tuned on random kits with more torque checks and pedestal mounts
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 80 --seed 1 --init universal --out RUN --option combine=min --option kits_per_batch=16 --option kit_torque_share=0.5 --option kit_pedestals=0.5 --option learning_rate=0.00025 --option temperature_start=0.05 --option random_robots_start=0.2 --option validation_count=20 "$@"
