"""The tool check of handmade-6dof's gripper on each module that can hold it, at every target of one task.

    python holders.py TASK.json    (session 16: set-049 of `modsyn tasks generate --seed 7`)
"""
import sys
from pathlib import Path

import numpy as np

from modsyn.registry import registry
from modsyn.task import Task
from modsyn.tool_check import Allowance, blocking

ms = registry().module_set(str(Path(__file__).resolve().parents[2] / "catalogues" / "handmade-6dof.json"))
task = Task.load(sys.argv[1])
gripper = ms["gripper"]
for h in np.flatnonzero(ms.follows[:, ms.index("gripper")]):
    holder = ms.modules[h]
    for i, t in enumerate(task.targets):
        proof = blocking(gripper, t, task, i, max_cells=200_000, holder=holder, allowance=Allowance(10**7))
        if proof:
            print(f"{holder.name}: {proof.message()} ({proof.cells} cells)")
            break
    else:
        print(f"{holder.name}: not proven at any target")
