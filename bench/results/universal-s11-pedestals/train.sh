#!/bin/bash
# session 11, code of commit e5571d8: the session-10 universal network fine-tuned with the cap, pedestal mounts and more torque-limited kits
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 100 --seed 4 --init universal --out RUN --option combine=min --option kits_per_batch=16 --option learning_rate=0.00025 --option temperature_start=0.1 --option random_robots_start=0.3 --option validation_count=10 --option cost_cap=0.75 --option kit_pedestals=0.5 --option kit_torque_share=0.5 "$@"
