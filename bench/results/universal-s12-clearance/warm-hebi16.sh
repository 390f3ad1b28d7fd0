#!/bin/bash
# session 12, code of commit ce76e2f: warm start of the session-11 universal network (shipped) on hebi-16-torque, 24 validation sets (session 11 used 12: a fairer pick)
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --set hebi-16-torque --init universal --minutes 22 --seed 3 --option validate_every=4000 --option validation_count=24 --option learning_rate=0.0001 --out RUN "$@"
