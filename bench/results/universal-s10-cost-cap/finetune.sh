#!/bin/bash
# session 10, code of commit 7ce2a9b: the session-8 universal network fine-tuned with cost_cap=0.75 (run beside scratch.sh)
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 75 --seed 2 --init universal --out RUN --option combine=min --option kits_per_batch=16 --option learning_rate=0.00025 --option temperature_start=0.1 --option random_robots_start=0.3 --option validation_count=10 --option cost_cap=0.75 "$@"
