#!/bin/bash
# session 14, code of commit 37071a2: the shipped universal network (session 11) fine-tuned with session 11's options and broad parts, judged on handmade-dev-b (validation seed 2020, not the seed-99 development tasks), every judged checkpoint kept
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 75 --seed 14 --init universal --out RUN --option combine=min --option kits_per_batch=16 --option learning_rate=0.00025 --option temperature_start=0.1 --option random_robots_start=0.3 --option cost_cap=0.75 --option kit_pedestals=0.5 --option kit_torque_share=0.5 --option kit_broad=0.5 --option validation_module_set=WORKTREE/bench/dev_catalogues/handmade-dev-b.json --option validation_count=16 --option validation_evaluations=150 --option validation_seconds=20 --option validate_every=8000 --option keep_validated=true "$@"
