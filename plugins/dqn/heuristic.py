"""`dqn`: the learned heuristic of the paper (sections 3.1-3.3, figure 4).

The network maps (arrangement one-hot n_max x N_m, target [p, n], 5x5x5 obstacle grid) to N_m Q-values: the expected
return of appending each module, where the return is eq. (7)-(8): minus the cost of every module still to be added
plus 1 if the finished robot reaches the target. Invalid modules are masked to -inf, so search can never pick them.

Heuristic of a child A + m of A, for targets T_1..T_N (eq. 11, plus the cost already paid):

    h = sum_i Q(A, T_i, O)[m] - N * cost(A)

The paper's eq. (11) is the plain sum of Q-values; Q only counts what is still to come, so that sum rates a deep
node above a shallow one that will end in the same robot. Adding the cost already paid makes h an estimate of the
final objective (6) for every node, equal to it at terminal actions as eq. (10) states, and so comparable across
depths. `past_cost=False` gives the paper's form.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modsyn.hookspecs import hookimpl

WEIGHTS = Path(__file__).parent / "weights"


def _torch():
    import torch
    return torch


def build_network(n_max: int, n_modules: int, grid_shape=(5, 5, 5), hidden=256, channels=16):
    """Conv3D over the grid, fully connected ReLU layers over [arrangement, target, grid features]."""
    torch = _torch()
    nn = torch.nn

    class QNetwork(nn.Module):
        def __init__(self):
            super().__init__()
            self.n_max, self.n_modules, self.grid_shape = n_max, n_modules, tuple(grid_shape)
            self.conv = nn.Sequential(
                nn.Conv3d(1, channels, 3, padding=1), nn.ReLU(),
                nn.Conv3d(channels, channels, 3, stride=2, padding=1), nn.ReLU(),
                nn.Flatten(),
            )
            with torch.no_grad():
                n_conv = self.conv(torch.zeros(1, 1, *grid_shape)).shape[1]
            self.head = nn.Sequential(
                nn.Linear(n_max * n_modules + 6 + n_conv, hidden), nn.ReLU(),
                nn.Linear(hidden, hidden), nn.ReLU(),
                nn.Linear(hidden, hidden), nn.ReLU(),
                nn.Linear(hidden, n_modules),
            )

        def forward(self, arrangement, target, grid):
            g = self.conv(grid.unsqueeze(1))
            return self.head(torch.cat([arrangement.flatten(1), target, g], dim=1))

    return QNetwork()


def masked(q, mask):
    """Q-values with invalid modules at -inf: no argmax, softmax or heap can choose them."""
    torch = _torch()
    return torch.where(mask, q, torch.full_like(q, -torch.inf))


def weights_path(module_set_name: str) -> Path:
    return WEIGHTS / f"{module_set_name}.pt"


def save_checkpoint(path: Path, net, config: dict, extra: dict | None = None) -> None:
    """Write atomically: a killed run never leaves a half-written file behind."""
    torch = _torch()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"state_dict": net.state_dict(), "config": config, **(extra or {})}, tmp)
    tmp.replace(path)


def load_network(path: Path, module_set):
    torch = _torch()
    blob = torch.load(path, map_location="cpu", weights_only=False)
    cfg = blob["config"]
    if cfg["modules"] != list(module_set.names) or cfg["n_max"] != module_set.n_max:
        raise ValueError(f"{path}: trained for modules {cfg['modules']} (n_max {cfg['n_max']}), "
                         f"not for set {module_set.name} {list(module_set.names)}")
    net = build_network(cfg["n_max"], len(cfg["modules"]), tuple(cfg["grid_shape"]), cfg["hidden"], cfg["channels"])
    net.load_state_dict(blob["state_dict"])
    net.eval()
    return net, blob


class DQNHeuristic:
    name = "dqn"
    description = "learned Q-values of adding each module (UVFA + HER), summed over targets (eq. 11)"
    options = {
        "weights": (None, "path of a checkpoint (default: the shipped weights of the module set)"),
        "past_cost": (True, "add the cost already paid, so h estimates the final objective at every depth"),
    }

    def __init__(self, registry=None, weights=None, past_cost=True):
        self.weights = weights
        self.past_cost = bool(past_cost)
        self._nets: dict = {}

    @classmethod
    def available_for(cls, module_set) -> bool:
        return weights_path(module_set.name).exists()

    @classmethod
    def train(cls, **kwargs):
        from .train import train
        return train(**kwargs)

    @classmethod
    def with_network(cls, net, module_set, past_cost=True) -> "DQNHeuristic":
        """A heuristic around a network in memory (training validates with it)."""
        h = cls(past_cost=past_cost)
        h._nets[module_set.name] = net
        return h

    def network(self, module_set):
        key = module_set.name
        if key not in self._nets:
            path = Path(self.weights) if self.weights else weights_path(module_set.name)
            if not path.exists():
                raise LookupError(f"no DQN weights for module set {module_set.name} ({path}); train them with "
                                  f"`modsyn train --set {module_set.name} --out DIR` and pass "
                                  f"--heuristic-option weights=DIR/best.pt")
            self._nets[key] = load_network(path, module_set)[0]
        return self._nets[key]

    def prepare(self, module_set, task) -> None:
        self.network(module_set)

    def q_values(self, arrangement, task) -> np.ndarray:
        """Masked Q-values (N_T x N_m) of appending each module to `arrangement`, one row per target."""
        torch = _torch()
        net = self.network(arrangement.module_set)
        nt = len(task.targets)
        with torch.no_grad():
            a = torch.from_numpy(np.array(arrangement.one_hot)).expand(nt, -1, -1)
            t = torch.from_numpy(task.target_array.astype(np.float32))
            g = torch.from_numpy(np.array(task.occupancy())).expand(nt, -1, -1, -1)
            mask = torch.from_numpy(arrangement.valid_next()).expand(nt, -1)
            return masked(net(a, t, g), mask).numpy()

    def score(self, parent, children, task) -> np.ndarray:
        q = self.q_values(parent, task).sum(axis=0)  # one batched forward pass serves every child
        past = len(task.targets) * task.cost(parent) if self.past_cost else 0.0
        return np.array([q[c.indices[-1]] for c in children]) - past

