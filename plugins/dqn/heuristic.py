"""`dqn`: the learned heuristic of the paper (sections 3.1-3.3).

The network maps (arrangement, target [p, n], obstacles) to one Q-value per module: the expected return of appending
it, where the return is eq. (7)-(8): minus the cost of every module still to be added, plus 1 if the finished robot
reaches the target. Invalid modules are masked to -inf, so search can never pick them.

Heuristic of a child A + m of A, for targets T_1..T_N (eq. 11, plus the cost already paid):

    h = sum_i Q(A, T_i, O)[m] - N * cost(A)

The paper's eq. (11) is the plain sum of Q-values; Q only counts what is still to come, so that sum rates a deep
node above a shallow one that will end in the same robot. Adding the cost already paid makes h an estimate of the
final objective (6) for every node, equal to it at terminal actions as eq. (10) states, and so comparable across
depths. `past_cost=False` gives the paper's form. A network trained with `cost_cap` counts a catalogue's costs times
its `cost_scale` (features.py), and so does the cost already paid here.

`combine=min` puts N times the worst target's Q in place of the sum. A robot is feasible only if it reaches every
target, and the sum rates an arm sure of six targets of ten and hopeless on four (sum 6) like one at 0.6 on each;
only the second can be feasible, and only the worst target tells them apart. Where a network is unsure of some
targets (hebi-16-torque in workcells, docs/workcells.md) the worst target is the better guide. Each network's file
records the rule it was validated with (`combine` in its configuration; `sum` where none is named), its default.

`cost_share=c` adds (1 - c) N times the least cost of the robot a child can end in (`final_cost`), so that with
c = 0 h estimates the targets reached alone; the default, 1, is the objective (docs/any-kit.md, "Cost in h").

A network's file may also ask best-first to probe first (`probe`, `wants_probe`): where its estimates fall as an
arm grows, plain best-first keeps going back to shallower nodes (docs/workcells.md); or to dive (`dives`,
`wants_dives`: every robot evaluated after one path of expansions), where plain best-first on kits a network never
saw expands for seconds between evaluations (docs/any-kit.md).

Which network: the catalogue's own shipped weights where they exist (trained for exactly its modules), else the
shipped `universal` network, which reads modules by their features and so serves any catalogue of n_max <= 16
(`modsyn search`'s default for every such catalogue: BENCHMARKS.md, "Any kit", session 11). A
catalogue may ship two networks of its own, one per kind of scene (`scene_of`): `NAME` for the protocol's voxel
scenes, the paper's, and `NAME-workcells` for tasks with obstacle shapes of their own (shelves, tables, bins, walls,
CoBRA's boxes: docs/workcells.md), fine-tuned from the first on a mix of both. Each is the better one on its kind
(BENCHMARKS.md, "Workcells"), so a task gets the network of its kind; `weights=` overrides the choice.
A weights file may name `members` (checkpoints beside it): a portfolio (`modsyn.interfaces.Portfolio`). With dives
its networks take turns by evaluation (`turns`: how many each per cycle, one each by default), each in an open set
of its own (best-first's `Turns`), so where one network rates a barren branch above all others another still finds
the robot, at a bounded multiple of its own robots; its `score` elsewhere is the networks' mean. The shipped
`universal` file is one: session 11's network, then `universal-near-misses`, its fine-tune on the search's near
misses, with two turns in three (docs/any-kit.md, "A portfolio"). Training from it (`--init universal`) starts from
its first network.
A universal network trained with `clearance` also reads each target's free lengths to the obstacles around it
(`modsyn.occupancy.clearance`, computed once per task in the base's frame). Full-pose targets are seen by their
position and tool axis (the z axis of their orientation): no network has been trained on orientations yet.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from modsyn.bounds import Completions
from modsyn.interfaces import Configurable, Option, between
from modsyn.occupancy import clearance, encoding_of
from modsyn.task import DEFAULT_WEIGHTS

from .features import KitArrays, cost_scale, module_features
from .reach import DOWN, completion_tables, geometry
from .network import _torch, geometry_form, load_network, masked

WEIGHTS = Path(__file__).parent / "weights"
UNIVERSAL = "universal"
COMBINE = ("sum", "min")


def weights_path(name: str) -> Path:
    return WEIGHTS / f"{name}.pt"


def scene_of(task) -> str:
    """`protocol` where a task's obstacles are grid voxels only (the paper's scenes), `workcells` where it has
    obstacle shapes of its own (boxes, spheres, cylinders)."""
    return "workcells" if task.boxes or task.spheres or task.cylinders else "protocol"


def own_weights(module_set, scene: str = "protocol") -> Path | None:
    """The shipped network trained for exactly this catalogue (same modules in the same order, same n_max) and
    this kind of scene."""
    path = weights_path(module_set.name if scene == "protocol" else f"{module_set.name}-{scene}")
    if not path.exists():
        return None
    record = json.loads(path.with_suffix(".json").read_text())
    cfg = record["config"]
    if cfg.get("architecture", "one-hot") == "one-hot":
        if cfg["modules"] != list(module_set.names) or cfg["n_max"] != module_set.n_max:
            return None
    elif record.get("module_set", cfg.get("module_set")) not in (None, module_set.name):
        return None  # a universal network fine-tuned for another catalogue
    return path


def universal_refusal(n_max: int, module_set) -> str | None:
    """Why a universal network whose state holds `n_max` modules cannot score this catalogue (None: it can). The
    rule's one home: `modsyn search`'s default and loading a network both ask it."""
    if module_set.n_max > n_max:
        return f"the universal network takes catalogues of n_max <= {n_max}; set {module_set.name} has n_max " \
               f"{module_set.n_max}"
    return None


def _resolve(weights) -> Path:
    """A `weights` option: a path, or the name of shipped weights (e.g. `universal`)."""
    p = Path(str(weights))
    if p.suffix != ".pt" and weights_path(str(weights)).exists():
        return weights_path(str(weights))
    return p


class LoadedNetwork:
    """A network with what it needs to score one catalogue: its input form, and the catalogue as arrays."""

    def __init__(self, net, config: dict, module_set, probe=False, dives=False):
        self.net, self.config, self.module_set = net, config, module_set
        for name, value in (("probe", probe), ("dives", dives)):
            if not isinstance(value, bool):  # a checkpoint file's field, so refused by name
                raise ValueError(f"{name} {value!r} is not true or false")
        self.probe, self.dives = probe, dives
        # (task, parameter versions, targets, grid features, frozen head, targets in the base frame as numpy, gravity
        # in the base frame, the targets' clearance) of the last task scored
        self._task = None
        self._kit_part = None  # (parameter versions, the network's catalogue part)
        params = list(net.parameters())
        self._first, self._last = params[0], params[-1]
        self.combine = config.get("combine", "sum")
        if self.combine not in COMBINE:  # a checkpoint file's field, so refused by name rather than read as `min`
            raise ValueError(f"combine {self.combine!r} is not one of {', '.join(COMBINE)}")
        self.universal = config.get("architecture", "one-hot") == "universal"
        # Q counts this catalogue's costs times the `cost_scale` it was trained with (1 without `cost_cap`)
        self.cost_scale = cost_scale(module_set, config.get("cost_cap"),
                                     config.get("w_joints", DEFAULT_WEIGHTS["joints"]),
                                     config.get("w_mass", DEFAULT_WEIGHTS["mass"]))
        if self.universal:
            refusal = universal_refusal(net.n_max, module_set)
            if refusal:
                raise ValueError(refusal)
            torch = _torch()
            kit = KitArrays.of(module_set, 0.0, 0.0)
            self.kit = torch.from_numpy(kit.features)[None]
            self.kit_valid = torch.from_numpy(kit.valid)[None]
            self.torque = torch.tensor([float(kit.torque)])
            self.module_features = np.array([module_features(m) for m in module_set.modules])
            self.form = geometry_form(net)
            self.tables = completion_tables(module_set) if net.reach else None
        elif config["modules"] != list(module_set.names) or config["n_max"] != module_set.n_max:
            raise ValueError(f"network trained for modules {config['modules']} (n_max {config['n_max']}), not for "
                             f"set {module_set.name} {list(module_set.names)}")

    def _task_inputs(self, task):
        """The targets, the grid's convolution features and (one-hot networks) the head's weights frozen for them
        (`frozen`) of a task: the same for every node of one search, and most of a forward pass, so they are
        computed once per task (the last one is kept)."""
        # a network in training changes in place between validations (every parameter at each optimizer step): the
        # versions of its first and last parameters are part of the key
        version = (self._first._version, self._last._version)
        if self._task is not None and self._task[0] is task and self._task[1] == version:
            return self._task[2:5]
        torch = _torch()
        local = task.in_base_frame()  # the networks were trained with the base at the origin
        nt = len(local.targets)
        t = torch.from_numpy(local.target_array.astype(np.float32))
        with torch.no_grad():
            kind = self.config.get("obstacles", "overlap" if self.universal else "centres")
            if self.universal or kind == "overlap":  # the two channels of modsyn.occupancy
                g = torch.from_numpy(np.array(encoding_of(local, kind=kind)))
                g = self.net.conv(g[None]).expand(nt, -1)  # one scene for every target: convolved once
            else:  # the paper's one channel
                g = torch.from_numpy(np.array(local.occupancy()))
                g = self.net.conv(g[None, None]).expand(nt, -1)
            frozen = None if self.universal else self.net.frozen(t, g)
        # gravity, -z in the world, in the base's frame (the static loads' `down`)
        down = -np.asarray(task.base, dtype=float)[2, :3] if task.base is not None else DOWN
        free = torch.from_numpy(np.array(clearance(local))) if getattr(self.net, "clearance", False) else None
        self._task = (task, version, t, g, frozen, local.target_array, down, free)
        return t, g, frozen

    def _catalogue(self):
        """The network's catalogue part (`catalogue`), computed once per parameter version (see `_task_inputs`)."""
        version = (self._first._version, self._last._version)
        if self._kit_part is None or self._kit_part[0] != version:
            self._kit_part = (version, self.net.catalogue(self.kit, self.kit_valid))
        return self._kit_part[1]

    def q_values(self, arrangement, task, mask: bool = True) -> np.ndarray:
        """Q-values (N_T x N_m) of appending each module to `arrangement`, one row per target; invalid modules at
        -inf unless `mask` is false (a caller that reads valid modules only need not pay for the mask)."""
        torch = _torch()
        t, g, frozen = self._task_inputs(task)
        nt = len(t)
        with torch.no_grad():
            if self.universal:
                seq = np.zeros((self.net.n_max, self.module_features.shape[1]), dtype=np.float32)
                seq[:len(arrangement)] = self.module_features[list(arrangement.indices)]
                inputs = None
                if any(self.form):  # the arrangement's geometry at each target, in the base's frame
                    n = len(arrangement)
                    inputs = torch.from_numpy(geometry(seq[None], [n], [arrangement.indices[-1] if n else 0],
                                                       self._task[5], self.tables, *self.form, task.payload,
                                                       self._task[6]))
                q = self.net.scores(torch.from_numpy(seq)[None], None, None, self.torque, t, g[:1], inputs,
                                    self._catalogue(), clearance=self._task[7])
            else:
                q = self.net.scores_of(arrangement.indices, frozen)
            if mask:
                q = masked(q, torch.from_numpy(arrangement.valid_next()).expand(nt, -1))
            return q.numpy()


def portfolio(path: Path, record: dict) -> tuple[list[Path], tuple[int, ...]]:
    """The checkpoints the weights file `path` (its configuration `record`) names as its `members` (a portfolio,
    `Portfolio`), names of checkpoints in its own folder so that a file can point nowhere else, and its `turns`:
    evaluations per cycle of itself and of each member (default one each)."""
    names = record.get("members", [])
    if not isinstance(names, list) or not all(isinstance(n, str) and n and Path(n).name == n and n not in (".", "..")
                                              for n in names):
        raise ValueError(f"{path}: members must be a list of checkpoint names in the same folder, got {names!r}")
    paths = [Path(path).parent / (n if n.endswith(".pt") else f"{n}.pt") for n in names]
    for p in paths:
        if not p.exists():
            raise ValueError(f"{path}: member {p.name} is missing (looked in {p.parent})")
    shares = record.get("turns", [1] * (1 + len(paths)))
    if not (isinstance(shares, list) and len(shares) == 1 + len(paths)
            and all(type(n) is int and 1 <= n <= 100 for n in shares)):
        raise ValueError(f"{path}: turns must be a list of {1 + len(paths)} whole numbers 1-100 (itself, then each "
                         f"member), got {shares!r}")
    return paths, tuple(shares)


class Networks(NamedTuple):
    """What one weights file gives a catalogue: its own network then its `members`' (a portfolio, `Portfolio`),
    their checkpoint names, and the evaluations per cycle of each (`turns`). The file's own network decides `probe`
    and `dives`."""
    networks: tuple[LoadedNetwork, ...]
    names: tuple[str, ...]
    shares: tuple[int, ...]

    @property
    def own(self) -> LoadedNetwork:
        return self.networks[0]


def _loaded(path: Path, module_set) -> Networks:
    """The networks of checkpoint `path` for `module_set`: its own, then the members its file names. The file's own
    network and its list of members are checked before any member is read, so a bad file is reported as itself."""
    own, record = _one(path, module_set)
    paths, shares = portfolio(path, record)
    members = []
    for p in paths:
        member, member_record = _one(p, module_set)
        if member_record.get("members"):
            raise ValueError(f"{path}: member {p.name} has members of its own (a portfolio is one level deep)")
        members.append(member)
    return Networks((own, *members), tuple(p.stem for p in (path, *paths)), shares)


def _one(path: Path, module_set) -> tuple[LoadedNetwork, dict]:
    """The network of checkpoint `path` for `module_set`, and the file's record."""
    net, record = load_network(path)
    try:
        return LoadedNetwork(net, record["config"], module_set, record.get("probe", False),
                             record.get("dives", False)), record
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def final_cost(child, task) -> float:
    """A lower bound on the cost of the robot `child` ends in: its own cost and its cheapest completion's."""
    if child.complete:
        return task.cost(child)
    rest = Completions.of(child.module_set).least_cost(child.indices[-1], len(child), task.w_joints, task.w_mass,
                                                        0.0)
    return task.cost(child) + (rest if np.isfinite(rest) else 0.0)


class DQNHeuristic(Configurable):
    name = "dqn"
    description = "learned Q-values of adding each module (UVFA + HER), summed over targets (eq. 11)"
    options = {
        "weights": Option(None, str, "checkpoint path or shipped name (default: the set's own weights, else "
                                     "`universal`)"),
        "past_cost": Option(True, bool, "add the cost already paid, so h estimates the final objective at every "
                                        "depth"),
        "combine": Option(None, str, "how the targets' Q-values combine: sum (eq. 11) or min (N times the worst "
                                     "target's); default: the one the network was validated with",
                          lambda v: None if v in COMBINE else f"must be one of {', '.join(COMBINE)}"),
        "cost_share": Option(1.0, float, "how much of the robot's cost h counts: 1, the objective (6); less adds "
                                         "back that share of the least cost the finished robot can have",
                             between(0.0, 1.0)),
    }

    def __init__(self, registry=None, *, weights, past_cost, combine, cost_share=1.0):
        self.weights = None if weights is None else str(weights)  # typed and checked by the option table
        self.past_cost = past_cost
        self.combine = combine
        self.cost_share = cost_share
        self._nets: dict = {}
        self._in_memory = None  # (network, config) of a network being trained

    @classmethod
    def available_for(cls, module_set) -> bool:
        """A network can score this catalogue: its own shipped one, else the universal network, which takes any
        catalogue of n_max up to its own (16). What `modsyn search` needs to choose dqn by default."""
        if own_weights(module_set) is not None:
            return True
        path = weights_path(UNIVERSAL)
        if not path.exists():
            return False
        n_max = json.loads(path.with_suffix(".json").read_text())["config"]["n_max"]
        return universal_refusal(n_max, module_set) is None

    @classmethod
    def train(cls, **kwargs):
        from .train import train
        return train(**kwargs)

    @classmethod
    def with_network(cls, net, config: dict, past_cost=True) -> "DQNHeuristic":
        """A heuristic around a network in memory (training validates with it), for every catalogue it can take."""
        h = cls(past_cost=past_cost)
        h._in_memory = (net, config)
        return h

    def weights_for(self, module_set, task=None) -> Path:
        """The weights option's, else the catalogue's own for `task`'s kind of scene, else its own protocol network,
        else `universal`."""
        if self.weights:
            path = _resolve(self.weights)
        else:
            scene = "protocol" if task is None else scene_of(task)
            path = own_weights(module_set, scene) or own_weights(module_set) or weights_path(UNIVERSAL)
        if not path.exists():
            raise LookupError(f"no DQN weights for module set {module_set.name} ({path}); train them with "
                              f"`modsyn train --set {module_set.name} --out DIR` and pass "
                              f"--heuristic-option weights=DIR/best.pt")
        return path

    def networks(self, module_set, task=None) -> Networks:
        """The networks that score this catalogue (for `task`'s kind of scene), loaded once."""
        scene = "protocol" if task is None or self.weights or self._in_memory is not None else scene_of(task)
        key = (module_set.key, scene)
        if key not in self._nets and self._in_memory is not None:
            self._nets[key] = Networks((LoadedNetwork(*self._in_memory, module_set),), ("in memory",), (1,))
        if key not in self._nets:
            self._nets[key] = _loaded(self.weights_for(module_set, task), module_set)
        return self._nets[key]

    def network(self, module_set, task=None) -> LoadedNetwork:
        """The weights file's own network for this catalogue."""
        return self.networks(module_set, task).own

    def prepare(self, module_set, task) -> None:
        self.network(module_set, task)

    def provenance(self, module_set, task) -> dict:
        """`Reports`: the weights this catalogue and task get (their name and file), for the result's record."""
        if self._in_memory is not None:
            return {"weights": "in memory"}
        path = self.weights_for(module_set, task)
        nets = self.networks(module_set, task)
        return {"weights": path.stem, "file": str(path),
                **({"members": list(nets.names[1:]), "turns": list(nets.shares)} if len(nets.networks) > 1 else {})}

    def q_values(self, arrangement, task) -> np.ndarray:
        return self.network(arrangement.module_set, task).q_values(arrangement, task)

    def wants_probe(self, module_set, task) -> bool:
        """`AsksProbe`: what the network's file says (`probe`; off where it says nothing)."""
        return self.network(module_set, task).probe

    def wants_dives(self, module_set, task) -> bool:
        """`AsksProbe`: what the network's file says (`dives`; off where it says nothing)."""
        return self.network(module_set, task).dives

    def turns(self, module_set, task) -> tuple[int, ...]:
        """`Portfolio`: evaluations per cycle of each network of the file (itself, then its `members`)."""
        return self.networks(module_set, task).shares

    def score_member(self, parent, children, task, member: int) -> np.ndarray:
        """`Portfolio`: h of each child by network `member` of the file (0: itself, then its `members`)."""
        return self._h(self.networks(parent.module_set, task).networks[member], parent, children, task)

    def score(self, parent, children, task) -> np.ndarray:
        """h of each child; for a file with `members`, the mean of its networks' h (what they agree on)."""
        nets = self.networks(parent.module_set, task).networks
        if len(nets) == 1:
            return self._h(nets[0], parent, children, task)
        return np.mean([self._h(net, parent, children, task) for net in nets], axis=0)

    def _h(self, loaded, parent, children, task) -> np.ndarray:
        q = loaded.q_values(parent, task, mask=False)  # one batched forward pass serves every child
        q = q.sum(axis=0) if (self.combine or loaded.combine) == "sum" else len(q) * q.min(axis=0)
        per_cost = len(task.targets) * loaded.cost_scale  # N costs, in the network's units
        past = per_cost * task.cost(parent) if self.past_cost else 0.0
        h = np.array([q[c.indices[-1]] for c in children]) - past
        if self.cost_share < 1.0:
            h += (1.0 - self.cost_share) * per_cost * np.array([final_cost(c, task) for c in children])
        return h
