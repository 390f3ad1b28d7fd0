#!/bin/bash
# session 12, code of commit ce76e2f: warm start of the session-11 universal network (shipped) on hebi-11, 12 validation sets (session 11's command)
cd WORKTREE && . VENV/bin/activate
export PYTHONPATH=WORKTREE OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec modsyn train --set hebi-11 --init universal --minutes 25 --seed 3 --option validate_every=4000 --option validation_count=12 --option learning_rate=0.0001 --out RUN "$@"
