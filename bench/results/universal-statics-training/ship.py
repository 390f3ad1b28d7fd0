"""Ship a universal checkpoint: plugins/dqn/weights/universal.{pt,json}, with the record the suite repeats
(validation under dives, evaluation budget only, per set). Usage: python ship.py RUN_DIR CHECKPOINT COMMAND NOTE"""
import json, shutil, sys, time
from pathlib import Path

from modsyn.registry import registry
from modsyn.search import Budget, search
from modsyn_plugins.dqn import train as dqn_train
from modsyn_plugins.dqn.heuristic import DQNHeuristic
from modsyn_plugins.dqn.heuristic import weights_path

run, ckpt, command, note = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
src = run / ckpt
rec = json.loads(src.with_suffix(".json").read_text())
cfg, stats = rec["config"], rec["stats"]
last = json.loads((run / "last.json").read_text())["stats"]
reg = registry()
tasks = dqn_train.validation_set(cfg["validation_seed"], cfg["validation_count"], cfg["validation_targets"],
                                 cfg["max_obstacles"])
kits = dqn_train.validation_kits(cfg["validation_seed"], len(tasks))
h = DQNHeuristic(weights=str(src))
sets = []
for ms, task in zip(kits, tasks):
    stack = dqn_train.evaluator_stack(reg, cfg["seed"], "torque" in ms.checks)
    r = search(task, ms, reg.searcher("best-first", dives=True), stack, h, Budget(None, cfg["validation_evaluations"], True))
    ff = r.first_feasible
    sets.append({"kit": ms.name, "task": task.name, "found": ff is not None,
                 "evaluations_to_first": ff.evaluations if ff else None})
    print(sets[-1], flush=True)
record = {"module_set": None, "command": command,
          "machine": "2-core x86_64 VM (AMD EPYC), no GPU, torch 2.13.0 CPU, one thread; the other core shared with other work",
          "kept": f"{ckpt}: the checkpoint validation kept" if ckpt == "best.pt" else ckpt,
          "episodes_trained": last["episodes"], "wall_seconds": last["seconds"],
          "kept_at_episode": stats["episodes"], "best_validation": stats["best_validation"],
          "validations": last["validations"], "dives": True,
          "dives_note": "chosen on development kits (docs/any-kit.md, Dives): on kits a network never saw, Algorithm 1 "
                        "expands for seconds between evaluations",
          "validation_dives": {"search": "best-first, dives, evaluation budget only",
                               "evaluations": cfg["validation_evaluations"], "sets": sets},
          "note": note}
dst = weights_path("universal")
shutil.copyfile(src, dst)
dst.with_suffix(".json").write_text(json.dumps({"config": cfg, **record}, indent=1) + "\n")
print("shipped", sum(s["found"] for s in sets), "of", len(sets))
