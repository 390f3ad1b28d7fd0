#!/bin/bash
# session 15, code of commit f0446fb (the torque check inside the IK: training labels on torque-checked kits now agree with the search's verdicts): the shipped universal network fine-tuned with session 14's options, judged on handmade-dev-b, every judged checkpoint kept
cd /work/runs/wt-ft && . /work/main/.venv/bin/activate
export PYTHONPATH=/work/runs/wt-ft OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --minutes 65 --seed 15 --init universal --out /work/runs/ft15/run --option combine=min --option kits_per_batch=16 --option learning_rate=0.00025 --option temperature_start=0.1 --option random_robots_start=0.3 --option cost_cap=0.75 --option kit_pedestals=0.5 --option kit_torque_share=0.5 --option kit_broad=0.5 --option validation_module_set=/work/runs/wt-ft/bench/dev_catalogues/handmade-dev-b.json --option validation_count=16 --option validation_evaluations=150 --option validation_seconds=20 --option validate_every=8000 --option keep_validated=true "$@"
