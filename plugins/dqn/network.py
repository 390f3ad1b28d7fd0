"""The Q-networks and their files.

`OneHotQNetwork` is the paper's (figure 4): the arrangement as n_max one-hot rows over one catalogue, so it serves
only the catalogue it was trained for. It reads obstacles as the paper did (`centres`: 1 where a voxel's centre is
inside an obstacle) or by exact overlap (`overlap`, `modsyn.occupancy`); `widen_to_overlap` turns a trained `centres`
network into an `overlap` one that scores every protocol task as before, the start of its fine-tuning on workcells. `UniversalQNetwork` takes modules by their features (`features.py`): the state
is the arrangement as a sequence of module feature vectors padded to n_max, plus a summary of the whole catalogue
(mean and max of its module embeddings, so the network knows what it could still add); each candidate module is
scored from its own features. Nothing depends on a module's index or name, so permuting or renaming a catalogue
permutes the scores with it, and the connection rule stays a mask.

Files: a checkpoint is `NAME.pt` holding tensors and plain numbers only (loaded with `weights_only=True`, so a file
can never run code) and `NAME.json` beside it with the configuration; anything else is refused by name.
"""
from __future__ import annotations

import json
from pathlib import Path

from modsyn.files import atomic_write, json_text

from modsyn.occupancy import CLEARANCE_DIRECTIONS

from .features import FEATURES
from .reach import KINEMATIC, geometry_width

ARCHITECTURES = ("one-hot", "universal")
OBSTACLE_INPUTS = {"centres": 1, "overlap": 2}  # Task.occupancy (the paper's), modsyn.occupancy (exact overlap)
CLEARANCE_WIDTH = len(CLEARANCE_DIRECTIONS)


def _torch():
    """torch, on one thread: these networks are small, so a second thread costs more than it gives (on a loaded
    2-core machine its spin-waits slowed a search many times over), and the IK wants the other core."""
    import torch
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    return torch


def _conv(torch, channels_in: int, channels: int):
    nn = torch.nn
    return nn.Sequential(nn.Conv3d(channels_in, channels, 3, padding=1), nn.ReLU(),
                         nn.Conv3d(channels, channels, 3, stride=2, padding=1), nn.ReLU(), nn.Flatten())


def build_network(n_max: int, n_modules: int, grid_shape=(5, 5, 5), hidden=256, channels=16, obstacles="centres"):
    """The paper's network: Conv3D over the grid, fully connected ReLU layers over [one-hot, target, grid]."""
    torch = _torch()
    nn = torch.nn

    class OneHotQNetwork(nn.Module):
        architecture = "one-hot"

        def __init__(self):
            super().__init__()
            self.n_max, self.n_modules, self.grid_shape = n_max, n_modules, tuple(grid_shape)
            self.obstacle_channels = OBSTACLE_INPUTS[obstacles]
            self.conv = _conv(torch, self.obstacle_channels, channels)
            with torch.no_grad():
                n_conv = self.conv(torch.zeros(1, self.obstacle_channels, *grid_shape)).shape[1]
            self.head = nn.Sequential(
                nn.Linear(n_max * n_modules + 6 + n_conv, hidden), nn.ReLU(),
                nn.Linear(hidden, hidden), nn.ReLU(),
                nn.Linear(hidden, hidden), nn.ReLU(),
                nn.Linear(hidden, n_modules),
            )

        def forward(self, arrangement, target, grid):
            """arrangement B x n_max x n_modules, target B x 6, grid B x 5 x 5 x 5 (`centres`) or B x 2 x 5 x 5 x 5."""
            return self.scores(arrangement, target, self.conv(grid.unsqueeze(1) if grid.dim() == 4 else grid))

        def scores(self, arrangement, target, grid_features):
            """`forward` from the grid's convolution features (`conv`), which one task shares across every call."""
            return self.head(torch.cat([arrangement.flatten(1), target, grid_features], dim=1))

        # Search scores one arrangement against every target of one task at each step. The head's first layer is
        # linear in [one-hot, target, grid], so its target-and-grid part is computed once per task (`frozen`), and
        # the one-hot part is the sum of the weight rows of the columns the arrangement sets, shared by every
        # target; the other layers' weights are kept transposed for torch.addmm, which skips a module call and a
        # transposed read per layer. Equal to `scores` up to float summation order.
        def frozen(self, target, grid_features):
            """What `scores_of` needs for one task, from the weights as they are now: (the first layer on the task's
            targets and grid features with its bias, N_T x hidden; the first layer's one-hot weights as rows;
            (bias, transposed weight) of each later layer)."""
            first, k = self.head[0], self.n_max * self.n_modules
            part = torch.addmm(first.bias, torch.cat([target, grid_features], dim=1), first.weight[:, k:].T)
            rows = first.weight[:, :k].T.contiguous()
            return part, rows, tuple((layer.bias, layer.weight.T.contiguous()) for layer in self.head[2::2])

        def scores_of(self, indices, frozen):
            """`scores` of the arrangement whose modules are `indices`, against the task `frozen` was made for."""
            part, rows, layers = frozen
            x = part + rows[[i * self.n_modules + m for i, m in enumerate(indices)]].sum(0)
            for bias, weight_t in layers:
                x = torch.addmm(bias, torch.relu(x), weight_t)
            return x

    return OneHotQNetwork()


def widen_to_overlap(net):
    """An `overlap` copy of a `centres` one-hot network: half of the first convolution's weights go to the
    `fraction` channel and half to `touched`. On protocol tasks, whose voxels are the network grid's, both channels
    are exactly the old 0/1 input, so every Q-value stays (up to float summation order). A thin board that misses
    every voxel centre, which the old input lost, now reads as a voxel at least half full, and fine-tuning learns
    the rest. (All of it on `fraction` would not do: the trained network's first ReLUs stay off for a board filling
    8 % of a voxel, so it would neither see the board nor get a gradient from it.)"""
    torch = _torch()
    if net.obstacle_channels != OBSTACLE_INPUTS["centres"]:
        raise ValueError("only a network reading obstacles at voxel centres can be widened")
    first = net.conv[0]
    wide = build_network(net.n_max, net.n_modules, net.grid_shape, net.head[0].out_features, first.out_channels,
                         "overlap")
    state = net.state_dict()
    w = state["conv.0.weight"]
    state["conv.0.weight"] = torch.cat([w / 2, w / 2], dim=1)  # halving is exact in binary floating point
    wide.load_state_dict(state)
    return wide


def build_universal(n_max: int = 16, embed: int = 64, hidden: int = 256, channels: int = 16, grid_shape=(5, 5, 5),
                    kinematics: bool = False, reach: bool = False, statics: bool = False, clearance: bool = False):
    """`kinematics`, `reach`, `statics`: the trunk also reads the arrangement's geometry at the target
    (`reach.geometry`, computed by the caller in numpy: `scores(..., geometry=)`), appended after the rest, so
    `with_kinematics` can add the chain summary to a trained network without changing a score. `clearance`: and,
    last of all, the target's free lengths along fixed directions (`modsyn.occupancy.clearance`: `scores(...,
    clearance=)`), so that `with_clearance` adds them to a trained network in the same way."""
    if statics and not reach:
        raise ValueError("statics=true needs reach=true: the static loads are taken in the least squares' pose")
    torch = _torch()
    nn = torch.nn

    class UniversalQNetwork(nn.Module):
        architecture = "universal"

        def __init__(self):
            super().__init__()
            self.n_max, self.kinematics, self.reach, self.statics = n_max, kinematics, reach, statics
            self.clearance = clearance
            self.encode = nn.Sequential(nn.Linear(FEATURES, embed), nn.ReLU(), nn.Linear(embed, embed), nn.ReLU())
            self.conv = _conv(torch, OBSTACLE_INPUTS["overlap"], channels)
            with torch.no_grad():
                n_conv = self.conv(torch.zeros(1, OBSTACLE_INPUTS["overlap"], *grid_shape)).shape[1]
            # sequence | catalogue mean, max | sums of the sequence's raw features (joints, mass, offsets) | torque
            # check | target | obstacles | geometry | clearance
            n_in = n_max * embed + 2 * embed + FEATURES + 1 + 1 + 6 + n_conv \
                + geometry_width(kinematics, reach, statics) + (CLEARANCE_WIDTH if clearance else 0)
            self.trunk = nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                       nn.Linear(hidden, hidden), nn.ReLU())
            # Q(s, m) = w . relu(A h(s) + B e(m) + b): a two-layer scorer of (state, candidate), cheap for many m
            self.state_to_score = nn.Linear(hidden, hidden // 2)
            self.module_to_score = nn.Linear(embed, hidden // 2, bias=False)
            self.score = nn.Linear(hidden // 2, 1)

        def forward(self, sequence, kit, kit_valid, torque, target, grid, geometry=None, clearance=None):
            """sequence B x n_max x F (zero rows past the arrangement's end), kit B x M x F, kit_valid B x M,
            torque B, target B x 6, grid B x 2 x 5 x 5 x 5, geometry B x `reach.geometry_width` (`reach.geometry`, for a
            network with geometry inputs), clearance B x 26 (`occupancy.clearance`, for a network that reads it)
            -> Q B x M (unmasked)."""
            return self.scores(sequence, kit, kit_valid, torque, target, self.conv(grid), geometry, clearance=clearance)

        def catalogue(self, kit, kit_valid):
            """What the scores take from the catalogue alone (B x M x F, B x M): its modules' embeddings, their mean
            and max over the valid modules, and each module's part of the scorer. One search scores one catalogue at
            every node, so it computes these once (B = 1)."""
            e_kit = self.encode(kit)
            valid = kit_valid.unsqueeze(-1).to(e_kit.dtype)
            count = valid.sum(1).clamp(min=1.0)
            kit_mean = (e_kit * valid).sum(1) / count
            kit_max = torch.where(valid > 0, e_kit, torch.full_like(e_kit, -1e4)).max(1).values
            return kit_mean, kit_max, self.module_to_score(e_kit)

        def scores(self, sequence, kit, kit_valid, torque, target, grid_features, geometry=None, catalogue=None,
                   clearance=None):
            """`forward` from the grid's convolution features (`conv`), which one task shares across every call.
            `catalogue`: `catalogue(kit, kit_valid)` computed before (kit and kit_valid are then unused). The
            sequence, torque and catalogue may have one row for all B targets: one arrangement at many targets."""
            if self.clearance and clearance is None:
                raise ValueError("this network reads each target's clearance (occupancy.clearance): none was given")
            kit_mean, kit_max, module_scores = catalogue if catalogue is not None else self.catalogue(kit, kit_valid)
            present = (sequence.abs().sum(-1, keepdim=True) > 0).to(sequence.dtype)
            e_seq = self.encode(sequence) * present
            reach = torch.linalg.vector_norm(sequence[..., 5:8], dim=-1).sum(1, keepdim=True)
            parts = [e_seq.flatten(1), kit_mean, kit_max, sequence.sum(1), reach, torque.reshape(-1, 1).float(),
                     target, grid_features] + ([geometry] if self.kinematics or self.reach else []) \
                + ([clearance] if self.clearance else [])
            # the target and what follows the grid (geometry, clearance) are per target; a search shares the rest
            rows, per_row = target.shape[0], (6, *range(8, len(parts)))
            first = self.trunk[0]
            if rows > 1 and all(len(p) == 1 for i, p in enumerate(parts) if i not in per_row):
                # one arrangement in one scene at many targets: the first layer reads the shared inputs once
                y, col = first.bias, 0
                for p in parts:
                    y = y + p @ first.weight[:, col:col + p.shape[1]].T
                    col += p.shape[1]
            else:
                y = first(torch.cat([p.expand(rows, -1) for p in parts], dim=1))
            h = self.state_to_score(self.trunk[1:](y))
            return self.score(torch.relu(h.unsqueeze(1) + module_scores)).squeeze(-1)

    return UniversalQNetwork()


def geometry_form(net) -> tuple[bool, bool, bool]:
    """(kinematics, reach, statics): the geometry inputs a network reads (`reach.geometry`); none for a one-hot one."""
    return tuple(bool(getattr(net, form, False)) for form in ("kinematics", "reach", "statics"))


def with_kinematics(net):
    """A copy of a universal network that also reads the chain summary (`reach.chain_summary`), through new trunk
    inputs whose weights are 0:
    every score stays as it was, and fine-tuning learns to use them."""
    torch = _torch()
    if net.reach or net.clearance:  # its last inputs, which the chain summary would have to go before
        raise ValueError("with_kinematics takes a universal network without reach or clearance inputs")
    first = net.trunk[0]
    wide = build_universal(net.n_max, net.encode[0].out_features, first.out_features, net.conv[0].out_channels,
                           kinematics=True)
    state = net.state_dict()
    w = state["trunk.0.weight"]
    state["trunk.0.weight"] = torch.cat([w, torch.zeros(w.shape[0], KINEMATIC, dtype=w.dtype)], dim=1)
    wide.load_state_dict(state)
    return wide


def with_clearance(net):
    """A copy of a universal network that also reads each target's clearance (`modsyn.occupancy.clearance`), through
    new last trunk inputs whose weights are 0: every score stays as it was, and fine-tuning learns to use them."""
    torch = _torch()
    first = net.trunk[0]
    wide = build_universal(net.n_max, net.encode[0].out_features, first.out_features, net.conv[0].out_channels,
                           kinematics=net.kinematics, reach=net.reach, statics=net.statics, clearance=True)
    state = net.state_dict()
    w = state["trunk.0.weight"]
    state["trunk.0.weight"] = torch.cat([w, torch.zeros(w.shape[0], CLEARANCE_WIDTH, dtype=w.dtype)], dim=1)
    wide.load_state_dict(state)
    return wide.train(net.training)


def masked(q, mask):
    """Q-values with invalid modules at -inf: no argmax, softmax or heap can choose them."""
    torch = _torch()
    return torch.where(mask, q, torch.full_like(q, -torch.inf))


# -- files ----------------------------------------------------------------------------------------------------------
def save_checkpoint(path: Path, tensors: dict, config: dict, record: dict | None = None) -> None:
    """`path` (.pt): tensors and plain data only; `path`.json: the configuration (and `record`, e.g. statistics).
    Both atomic, the .pt last, so a killed run never leaves a .pt whose .json is missing or stale."""
    import io
    torch = _torch()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path.with_suffix(".json"), json_text({"config": config, **(record or {})}, indent=1))
    buf = io.BytesIO()
    torch.save(tensors, buf)
    atomic_write(path, buf.getvalue())


def load_checkpoint(path: Path) -> tuple[dict, dict]:
    """(tensors, record) of a checkpoint; refuses by name a file that is not one (never unpickles code)."""
    torch = _torch()
    path = Path(path)
    meta = path.with_suffix(".json")
    try:
        record = json.loads(meta.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: not a modsyn checkpoint (its configuration {meta.name} is missing)") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{meta}: not a modsyn checkpoint configuration ({e})") from None
    if not isinstance(record, dict) or not isinstance(record.get("config"), dict):
        raise ValueError(f"{meta}: not a modsyn checkpoint configuration (no `config` object)")
    try:
        tensors = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as e:  # UnpicklingError for anything that is not plain tensors and numbers
        raise ValueError(f"{path}: not a modsyn checkpoint ({type(e).__name__}: {str(e).splitlines()[0][:200]})") \
            from None
    if not isinstance(tensors, dict) or "state_dict" not in tensors:
        raise ValueError(f"{path}: not a modsyn checkpoint (no `state_dict`)")
    return tensors, record


def obstacle_input(cfg: dict) -> str:
    """The obstacle input a one-hot configuration names (the paper's `centres` when it names none)."""
    kind = cfg.get("obstacles", "centres")
    if kind not in OBSTACLE_INPUTS:
        raise ValueError(f"checkpoint configuration: obstacles {kind!r} is not one of {', '.join(OBSTACLE_INPUTS)}")
    return kind


def network_from_config(cfg: dict):
    """An untrained network of the architecture a configuration names."""
    try:
        arch = cfg.get("architecture", "one-hot")
        if arch == "universal":
            return build_universal(int(cfg["n_max"]), int(cfg["embed"]), int(cfg["hidden"]), int(cfg["channels"]),
                                   kinematics=bool(cfg.get("kinematics", False)), reach=bool(cfg.get("reach", False)),
                                   statics=bool(cfg.get("statics", False)),
                                   clearance=bool(cfg.get("clearance", False)))
        if arch == "one-hot":
            return build_network(int(cfg["n_max"]), len(cfg["modules"]), tuple(int(g) for g in cfg["grid_shape"]),
                                 int(cfg["hidden"]), int(cfg["channels"]), obstacle_input(cfg))
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"checkpoint configuration: bad or missing field {e}") from None
    raise ValueError(f"checkpoint configuration: architecture {arch!r} is not one of {', '.join(ARCHITECTURES)}")


def load_network(path: Path):
    """(network in eval mode, record) from a checkpoint file."""
    tensors, record = load_checkpoint(path)
    net = network_from_config(record["config"])
    try:
        net.load_state_dict(tensors["state_dict"])
    except (RuntimeError, TypeError) as e:
        raise ValueError(f"{path}: weights do not fit the configured network ({str(e).splitlines()[0][:200]})") \
            from None
    net.eval()
    return net, record
