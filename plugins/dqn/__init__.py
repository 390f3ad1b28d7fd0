"""`dqn`: the learned heuristic of the paper (sections 3.1-3.3), as a plugin package: the networks (`network`), their
module and obstacle inputs (`features`), the heuristic (`heuristic`) and the training loop (`train`, `env`)."""
from __future__ import annotations

from modsyn.hookspecs import hookimpl

from .heuristic import DQNHeuristic


@hookimpl
def modsyn_heuristics():
    return [DQNHeuristic]
