"""Training of the `dqn` heuristic's universal network, top to bottom (sections 3.1-3.2 of the paper, plus kits).

Each iteration: draw `kits_per_batch` catalogues (fresh random kits from `modsyn.synthetic.random_kit`, or the one
catalogue `module_set` names) and a batch of episodes over them (a random target and scene each: protocol voxels,
random boxes, or a workcell of `modsyn.workcell` with one of its targets), build one arrangement per episode by
Boltzmann exploration over the masked Q-values, evaluate all finished robots in one batched IK call (locally, or as
Ray tasks with `ray`, which run while the trainer stores and learns from the batch before), store the episodes, add
hindsight (HER) and FK-augmented copies whose targets the robot provably reaches, then take double-DQN gradient
steps on transitions sampled from the replay buffer. Every so often
the whole graph search (best-first + this network) runs on fixed validation tasks; a checkpoint is kept (`best.pt`)
when its per-set results beat the kept one's on evidence (`replaces`). `init` starts from a trained network (warm
start): a universal one, or the paper's one-hot network of the catalogue being trained, which keeps its form and is
widened to the exact-overlap obstacle input first (`network.widen_to_overlap`: it starts from the scores it had).

Rewards (eq. 7-8), gamma = 1: adding module m gives -scale * (w_J N_J(m) + w_M M(m)); the end-effector adds
reach(A', T) in {0, 1}. The curriculum `scale` and the number of obstacles grow from 0 to full over the first
`curriculum_episodes`. Rewards are recomputed from the stored sequence with the current scale when sampled.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

from modsyn.arrangement import Arrangement
from modsyn.bounds import Completions
from modsyn.evaluation import EvaluatorStack
from modsyn.files import atomic_write, json_text
from modsyn.occupancy import encoding_of, share_encodings
from modsyn.registry import registry
from modsyn.robot import Robot
from modsyn.search import Budget, search
from modsyn.synthetic import TORQUE_SHARE, random_kit, share_problem
from modsyn.task import Task, random_task

from . import env
from .features import KitArrays, masks
from .reach import completion_tables, geometry_width


# the training options that draw the random kits, and the `random_kit` argument each one is
KIT_OPTIONS = {"kit_torque_share": "torque_share", "kit_pedestals": "pedestals", "kit_broad": "broad",
               "kit_hebi_share": "hebi_share"}


@dataclass
class Config:
    module_set: str | None = None    # train for this catalogue only (e.g. fine-tuning); None: random kits
    init: str | None = None          # start from these weights (a path, or a shipped name such as `universal`)
    episodes: int = 1_000_000        # stop after this many episodes ...
    minutes: float | None = None     # ... or after this much wall time
    seed: int = 0
    episodes_per_batch: int = 64     # stepped and evaluated together
    kits_per_batch: int = 8          # catalogues drawn per batch (episodes pick one each)
    kit_torque_share: float = TORQUE_SHARE  # training kits that check torque limits (validation kits: the default)
    kit_pedestals: float = 0.0       # training kits' made-up mounts on a pedestal (`random_kit`)
    kit_broad: float = 0.0           # ... and made-up mounts and brackets of any tilt and turn (`random_kit`'s broad)
    kit_hebi_share: float = 0.5      # training kits made of HEBI's parts only (`random_kit`'s hebi_share)
    rehearsal: float = 0.0           # with `module_set`: this share of each batch's kits are random kits as in
                                     # universal training, so that a fine-tune keeps seeing what its network learnt
                                     # on (one catalogue's episodes alone pull it away from them)
    ik_restarts: int = 8             # restarts per training target
    buffer_episodes: int = 100_000   # replay buffer size (episodes; each holds up to n_max transitions)
    batch_size: int = 256
    learning_rate: float = 5e-4
    gradient_steps_per_batch: int = 8
    learning_starts: int = 0         # episodes stored before the first gradient step (0: once a sample fits): a
                                     # warm start's first steps otherwise fit the few hundred episodes it has seen
    target_sync: int = 250           # gradient steps between target-network copies
    temperature_start: float = 0.3   # Boltzmann exploration on Q (Q is on the scale of the reward, ~[-1, 1])
    temperature_end: float = 0.02
    temperature_episodes: int = 60_000
    random_robots_start: float = 0.5  # share of episodes that build a random arrangement of 1..7 joints instead:
    random_robots_end: float = 0.1    # exploration alone rarely builds long arms, and far targets need them
    curriculum_episodes: int | None = None  # None: 20,000 from scratch, 0 with `init`: a trained network starts
                                            # at full scale (a curriculum from 0 un-trains it: docs, "Warm start")
    max_obstacles: int = 10
    boxes_share: float = 0.4         # share of scenes made of random boxes (thin boards included), not voxels
    workcell_share: float = 0.0      # share of scenes from the workcell families (at full curriculum scale)
    near_surface: float = 0.0        # share of other scenes whose target lies just outside an obstacle's face
    workcell_pool: int = 256         # workcell scenes kept to draw from ...
    workcell_refresh: int = 2        # ... of which this many are replaced per batch
    obstacles: str = "overlap"       # the obstacle encoding the network sees (modsyn.occupancy.ENCODINGS)
    her: bool = True
    lower_bound: bool = False        # targets at least the return the stored episode got (see step 4)
    fk_targets: int = 2              # FK-augmented targets per finished robot
    search_every: int = 0            # every k-th batch also stores the robots a search with the current network
                                     # evaluates on a task of `validation_targets` targets, each robot at each target
                                     # an episode labelled by evaluating it there (its near misses; 0: never)
    search_evaluations: int = 30     # ... that search's evaluation budget
    w_joints: float = 0.025
    w_mass: float = 0.1
    cost_cap: float | None = None    # a kit's costs are scaled so its costliest robot costs at most this (features.
                                     # cost_scale; None: eq. 7 as written, where heavy kits learn to miss cheaply)
    n_max: int = 16                  # the longest arrangement the network's state holds
    max_modules: int = 48            # the largest catalogue the replay store holds
    embed: int = 64
    kinematics: bool = False         # universal network: the trunk also reads the chain's geometry (chain_summary)
    reach: bool = False              # ... and what the arrangement reaches and can still add (reach.reach_inputs)
    statics: bool = False            # ... and how near its joints are to their peak torque (reach.static_load)
    clearance: bool = False          # ... and how far each target is free along 26 directions (occupancy.clearance)
    hidden: int = 256
    channels: int = 16
    validation_count: int = 6
    validation_targets: int = 10
    validation_seed: int = 2020
    validation_evaluations: int = 20  # budget of each validation search: evaluations ...
    validation_seconds: float = 10.0  # ... and time (a poor network may expand many nodes between evaluations)
    validation_workcells: int = 0     # workcell validation sets per family, beside the protocol's
    validation_dives: bool = False    # validate with dives (the universal network's search) instead of Algorithm 1
    validation_module_set: str | None = None  # validate on this catalogue (a name or a file; default: the trained
                                      # catalogue, or random kits): a kit of the kind the network must be good on
    keep_validated: bool = False      # keep every validated checkpoint (validated/EPISODES.pt), to judge them later
    selection_alpha: float = 0.2      # a checkpoint replaces the kept one only on evidence: a sign test over the
                                      # validation sets at this level (`replaces`; 1: the averages alone)
    combine: str = "sum"              # how validation's search combines the targets' Q-values (heuristic option
                                      # `combine`); the network's file keeps it as its search default
    validate_every: int = 10_000      # episodes
    checkpoint_every: int = 2_000     # episodes
    ray: str | None = None            # evaluate rollouts as Ray tasks: `local` or a cluster address


def checked_overrides(overrides: dict) -> dict:
    """Hyper-parameters by name, each of its field's type (an int is accepted for a float), or refused by name."""
    import typing
    hints = typing.get_type_hints(Config)
    flags = {"module_set", "seed", "minutes", "episodes"}  # the command's own arguments
    out = {}
    for key, value in overrides.items():
        if key not in hints or key in flags:
            raise ValueError(f"training option {key!r}: unknown (known: {', '.join(sorted(set(hints) - flags))})")
        kinds = typing.get_args(hints[key]) or (hints[key],)
        if isinstance(value, bool) and bool not in kinds:
            raise ValueError(f"training option {key}: expected {hints[key]}, got {value!r}")
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, tuple(k for k in kinds if isinstance(k, type))):
            raise ValueError(f"training option {key}: expected {hints[key]}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"training option {key}: must be finite, got {value!r}")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value < 0:
            raise ValueError(f"training option {key}: must be >= 0, got {value!r}")
        out[key] = value
    return out


def network_config(cfg: Config) -> dict:
    return {**asdict(cfg), "architecture": "universal"}


def validation_set(seed: int, count: int, n_targets: int, max_obstacles: int) -> list:
    """The protocol task sets a run is validated on; the recorded seed regenerates them."""
    rng = np.random.default_rng(seed)
    return [random_task(rng, n_targets, max_obstacles, name=f"validation-{i}") for i in range(count)]


def validation_workcells(seed: int, per_family: int, n_targets: int, module_sets) -> list:
    """(catalogue, task) pairs: `per_family` workcells of every family, each built for one of `module_sets` in turn
    (a stream of their own, never drawn in training)."""
    from modsyn.workcell import FAMILIES, generate_workcell
    pairs = []
    for f, family in enumerate(sorted(FAMILIES)):
        for i in range(per_family):
            ms = module_sets[(f * per_family + i) % len(module_sets)]
            pairs.append((ms, generate_workcell(family, np.random.default_rng([seed, 2, f, i]), ms, n_targets)))
    return pairs


def validation_kits(seed: int, count: int) -> list:
    """Held-out random kits, one per validation set (a stream of their own, never drawn in training)."""
    rng = np.random.default_rng([seed, 1])
    return [random_kit(rng, f"validation-kit-{i}") for i in range(count)]


def evaluator_stack(reg, seed: int, torque: bool, pose_checks: bool = True,
                    retry_restarts: int | None = None) -> EvaluatorStack:
    """Training's and validation's evaluators; `pose_checks` and `retry_restarts` (None: its default) are casadi-ik's
    options. A checkpoint's record says which its validation had (`ik_pose_checks`, `ik_retry_restarts`); a record
    older than an option lacks its key, and its IK had none (pose checks off, no second round)."""
    ik = {"seed": seed, "pose_checks": pose_checks, **({} if retry_restarts is None else
                                                        {"retry_restarts": retry_restarts})}
    return EvaluatorStack([reg.evaluator("casadi-ik", **ik)] + ([reg.evaluator("torque")] if torque else []))


def validation_runs(heuristic, pairs, stack_factory, evaluations: int, seconds: float | None,
                    dives: bool = False) -> list[tuple[int, float] | None]:
    """The graph search on each (catalogue, task) pair: (evaluations, seconds) to its first robot, or None. Algorithm
    1, or with `dives` best-first with dives, whatever a network's file asks for later: checkpoints are compared
    under one search."""
    runs = []
    for ms, task in pairs:
        res = search(task, ms, registry().searcher("best-first", probe=False, dives=dives), stack_factory(ms),
                     heuristic, Budget(seconds, evaluations))
        first = res.first_feasible
        runs.append((first.evaluations, first.seconds) if first else None)
    return runs


def summarise(runs) -> tuple[int, float, float]:
    """`validation_runs` summed up: (sets solved, mean evaluations to first, mean seconds; inf if none solved)."""
    done = [r for r in runs if r]
    return (len(done), float(np.mean([e for e, _ in done])) if done else math.inf,
            float(np.mean([s for _, s in done])) if done else math.inf)


def validate(heuristic, pairs, stack_factory, evaluations: int, seconds: float | None, dives: bool = False):
    """The graph search on (catalogue, task) pairs, summed up (`summarise`)."""
    return summarise(validation_runs(heuristic, pairs, stack_factory, evaluations, seconds, dives))


def sign_test(wins: int, losses: int) -> float:
    """One-sided sign test: the chance of at least `wins` heads in `wins + losses` tosses of a fair coin."""
    n = wins + losses
    return sum(math.comb(n, k) for k in range(wins, n + 1)) / 2 ** n


def replaces(candidate: dict, kept: dict | None, alpha: float) -> bool:
    """Whether a validated checkpoint replaces the kept one: it solves more sets, or as many in fewer evaluations on
    average, and it is better on more of the sets where the two differ than a fair coin would make it (one-sided sign
    test at `alpha`; a set not solved is worse than any solved). The averages of a few sets swing with one set: a
    fine-tune whose checkpoints beat its start by one evaluation on one set kept a checkpoint that needs 1.3-5x the
    start's evaluations on the benchmark (docs/any-kit.md, "Warm start"). Records older than per-set results are
    judged by the averages alone."""
    if kept is None:
        return True

    def score(r):
        return (r["found"], -(r["evaluations_to_first"] or 0.0))
    if score(candidate) <= score(kept):
        return False
    a, b = candidate.get("per_set"), kept.get("per_set")
    if a is None or b is None or len(a) != len(b):
        return True
    a, b = ([math.inf if e is None else e for e in r] for r in (a, b))
    return sign_test(sum(x < y for x, y in zip(a, b)), sum(x > y for x, y in zip(a, b))) <= alpha


class RolloutEvaluator(Protocol):
    """What the trainer evaluates its finished robots with: (arrangement, task, torque) triples in, for each whether
    it reaches and its joint angles at the first target out. `submit` starts the work and returns what collects it;
    `submit_geometry` does the same for `env.episode_geometry` of a batch's stored episodes (a network with geometry
    inputs), so that a cluster computes them beside the evaluations instead of the trainer."""

    def submit(self, triples) -> Callable[[], list[tuple[bool, np.ndarray]]]: ...

    def submit_geometry(self, kits, tables, seqs, targets, n_max: int, form) -> Callable[[], list[np.ndarray]]: ...

    def __call__(self, triples) -> list[tuple[bool, np.ndarray]]: ...


@dataclass
class Acted:
    """One batch between acting and storing: its catalogues, tasks, arrangements and the evaluation under way."""
    scale: float
    n_obstacles: int
    temperature: float
    batch_sets: list
    slots: list
    which: np.ndarray
    kit_slots: np.ndarray
    kit_table: np.ndarray
    tables: np.ndarray | None
    workcells: float
    tasks: list
    seqs: list
    arrangements: list
    where: list
    results: Callable[[], list]


class LocalEvaluator:
    """Evaluates (arrangement, task, torque) triples here, one batched IK call per evaluator stack."""

    def __init__(self, reg, seed: int):
        self.stacks = {t: evaluator_stack(reg, seed, t) for t in (False, True)}

    def submit(self, triples) -> Callable[[], list[tuple[bool, np.ndarray]]]:
        done = self(triples)  # nothing runs beside the trainer here
        return lambda: done

    def submit_geometry(self, kits, tables, seqs, targets, n_max: int, form) -> Callable[[], list[np.ndarray]]:
        done = env.episode_geometry(kits, tables, seqs, targets, n_max, form)
        return lambda: done

    def __call__(self, triples) -> list[tuple[bool, np.ndarray]]:
        out: list = [None] * len(triples)
        for torque, stack in self.stacks.items():
            idx = [i for i, (_, _, t) in enumerate(triples) if t == torque]
            if idx:
                evs = stack.evaluate_many([(Robot(triples[i][0]), triples[i][1]) for i in idx])
                for i, ev in zip(idx, evs):
                    out[i] = (ev.feasible, np.asarray(ev.targets[0].joint_angles))
        return out


def train(module_set=None, out: str | Path = "dqn-run", episodes: int | None = None, minutes: float | None = None,
          resume: bool = False, seed: int = 0, progress: bool = True, validation_pairs: list | None = None,
          **overrides) -> dict:
    """Train into `out` (random kits, or the catalogue `module_set`: a name or a ModuleSet); returns the summary
    written to training.json. `validation_pairs` replaces the generated (catalogue, task) validation pairs."""
    from tqdm import tqdm

    from .heuristic import COMBINE, DQNHeuristic, _resolve
    from .network import (OBSTACLE_INPUTS, _torch, geometry_form, load_checkpoint, load_network, masked,
                          network_from_config, save_checkpoint, widen_to_overlap, with_clearance, with_kinematics)
    torch = _torch()  # on one thread

    reg = registry()
    fixed = reg.module_set(module_set) if isinstance(module_set, str) else module_set
    cfg = Config(module_set=None if fixed is None else fixed.name, seed=seed, minutes=minutes,
                 **checked_overrides(overrides))
    if episodes is not None:
        cfg.episodes = episodes
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    from modsyn.occupancy import ENCODINGS
    if cfg.obstacles not in ENCODINGS:
        raise ValueError(f"training option obstacles: {cfg.obstacles!r} is not one of {', '.join(ENCODINGS)}")
    if cfg.curriculum_episodes is None:
        cfg.curriculum_episodes = 0 if cfg.init else 20_000
    problem = share_problem(**{option: getattr(cfg, option) for option in KIT_OPTIONS})  # before any kit is drawn
    if problem:
        raise ValueError("training option {}: {}".format(*problem))
    if not 0 < cfg.selection_alpha <= 1:
        raise ValueError(f"training option selection_alpha: must be in (0, 1], got {cfg.selection_alpha!r}")
    if cfg.combine not in COMBINE:
        raise ValueError(f"training option combine: {cfg.combine!r} is not one of {', '.join(COMBINE)}")
    if not 0 <= cfg.rehearsal < 1:
        raise ValueError(f"training option rehearsal: must be within [0, 1), got {cfg.rehearsal!r}")
    if cfg.rehearsal and fixed is None:
        raise ValueError("training option rehearsal: mixes random kits into a one-catalogue run; name the catalogue "
                         "with --set")
    if fixed is not None and fixed.n_max > cfg.n_max:
        raise ValueError(f"set {fixed.name}: n_max {fixed.n_max} exceeds the network's {cfg.n_max}")

    config_blob = network_config(cfg)
    init_net = None
    if cfg.init:
        init_net, init_record = load_network(_resolve(cfg.init))
        if "validation_dives" not in overrides:  # fine-tuning is judged under the search the network ships with
            cfg.validation_dives = init_record.get("dives", False) is True
        for kept in ("combine", "cost_cap"):  # ... and keeps how it combines targets and scales costs, unless asked
            if kept not in overrides and kept in init_record.get("config", {}):
                setattr(cfg, kept, init_record["config"][kept])
        if init_net.architecture == "one-hot" and cfg.rehearsal:
            raise ValueError(f"--init {cfg.init}: a one-hot network cannot rehearse random kits (rehearsal)")
        if init_net.architecture == "one-hot":
            # the paper's network of one catalogue: fine-tuned on it alone, reading obstacles by exact overlap (a
            # `centres` network is widened first, so it starts from the scores it had)
            known = init_record["config"]
            if fixed is None or known["modules"] != list(fixed.names) or known["n_max"] != fixed.n_max:
                raise ValueError(f"--init {cfg.init}: a one-hot network is fine-tuned only on the catalogue it was "
                                 f"trained for ({', '.join(known['modules'])}); name it with --set")
            if cfg.obstacles != "overlap":
                raise ValueError(f"--init {cfg.init}: a one-hot network is fine-tuned with obstacles=overlap")
            if cfg.clearance:
                raise ValueError(f"--init {cfg.init}: clearance is an input of the universal network only")
            if init_net.obstacle_channels != OBSTACLE_INPUTS["overlap"]:
                init_net = widen_to_overlap(init_net)
            cfg.n_max, cfg.hidden, cfg.channels = init_net.n_max, init_net.head[0].out_features, \
                init_net.conv[0].out_channels
            config_blob = {**asdict(cfg), "architecture": "one-hot", "modules": list(fixed.names),
                           "grid_shape": list(init_net.grid_shape), "obstacles": "overlap"}
        else:  # a universal network keeps its form; `kinematics` and `clearance` add inputs to one without them
            if cfg.kinematics and not init_net.kinematics:
                init_net = with_kinematics(init_net)
            if cfg.clearance and not init_net.clearance:
                init_net = with_clearance(init_net)
            cfg.kinematics, cfg.clearance = init_net.kinematics, init_net.clearance
            for form in ("reach", "statics", "clearance"):  # inputs it cannot gain or lose: asked for, they must match
                if form in overrides and overrides[form] != getattr(init_net, form):
                    raise ValueError(f"--init {cfg.init}: {form}={str(getattr(init_net, form)).lower()} is the "
                                     f"network's form")
                setattr(cfg, form, getattr(init_net, form))
            config_blob = network_config(cfg)

    def new_net():
        return network_from_config(config_blob)
    net, target_net = new_net(), new_net()
    if init_net is not None:
        net.load_state_dict(init_net.state_dict())
    target_net.load_state_dict(net.state_dict())
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)
    form = geometry_form(net)  # the geometry inputs, in `reach.geometry`'s order
    buffer = env.ReplayBuffer(cfg.buffer_episodes, cfg.n_max, cfg.obstacles, geometry=geometry_width(*form),
                              clearance=bool(getattr(net, "clearance", False)))
    pool = env.WorkcellPool(cfg.workcell_pool, encoding=cfg.obstacles) if cfg.workcell_share > 0 else None
    batches_alive = cfg.buffer_episodes // cfg.episodes_per_batch + 2
    store = env.KitStore(batches_alive * cfg.kits_per_batch, cfg.max_modules)
    stats = {"episodes": 0, "gradient_steps": 0, "seconds": 0.0, "best_validation": None, "validations": []}

    last = out / "last.pt"
    if resume and last.exists():
        tensors, record = load_checkpoint(last)
        net.load_state_dict(tensors["state_dict"])
        target_net.load_state_dict(tensors["target_state_dict"])
        optimizer.load_state_dict(tensors["optimizer"])
        stats = record["stats"]
        rng = np.random.default_rng([cfg.seed, stats["episodes"]])  # a fresh stream, not the killed run's
        if (out / "buffer.npz").exists():
            with np.load(out / "buffer.npz", allow_pickle=False) as d:
                buffer.load(d)
                store.load(d)

    if validation_pairs is None:
        tasks = validation_set(cfg.validation_seed, cfg.validation_count, cfg.validation_targets, cfg.max_obstacles)
        judge = fixed
        if cfg.validation_module_set:
            try:
                judge = reg.module_set(cfg.validation_module_set)
            except (LookupError, ValueError, OSError) as e:
                raise ValueError(f"training option validation_module_set: {e}") from None
        if judge is not None and judge.n_max > cfg.n_max:
            raise ValueError(f"training option validation_module_set: {judge.name}'s n_max {judge.n_max} exceeds "
                             f"the network's {cfg.n_max}")
        kits = [judge] * len(tasks) if judge is not None else validation_kits(cfg.validation_seed, len(tasks))
        validation_pairs = list(zip(kits, tasks))
        if cfg.validation_workcells:
            validation_pairs += validation_workcells(cfg.validation_seed, cfg.validation_workcells,
                                                     cfg.validation_targets, [judge] if judge else kits)
    heuristic = DQNHeuristic.with_network(net, config_blob)

    evaluate: RolloutEvaluator
    if cfg.ray:
        from .distributed import RayEvaluator
        evaluate = RayEvaluator(cfg.ray, cfg.seed)
    else:
        evaluate = LocalEvaluator(reg, cfg.seed)

    evaluate_retry = reg.options("evaluators", "casadi-ik", {})["retry_restarts"]  # evaluator_stack's IK, recorded

    def checkpoint(path, tensors_extra=None, record_extra=None):
        # the file asks for the search the checkpoints were compared under (`AsksProbe.wants_dives`)
        save_checkpoint(path, {"state_dict": net.state_dict(), **(tensors_extra or {})}, config_blob,
                        {"stats": stats, "dives": cfg.validation_dives, "ik_pose_checks": True,
                         "ik_retry_restarts": evaluate_retry,
                         **(record_extra or {})})

    def save_last():
        tmp = out / "buffer.tmp.npz"
        np.savez(tmp, **buffer.state(), **store.state())
        tmp.replace(out / "buffer.npz")
        checkpoint(last, {"target_state_dict": target_net.state_dict(), "optimizer": optimizer.state_dict()})

    def run_validation():
        net.eval()
        runs = validation_runs(heuristic, validation_pairs,
                               lambda ms: evaluator_stack(reg, cfg.seed, "torque" in ms.checks),
                               cfg.validation_evaluations, cfg.validation_seconds, cfg.validation_dives)
        net.train()
        found, ev, sec = summarise(runs)
        # none found: null in the record (JSON has no infinity)
        record = {"episodes": stats["episodes"], "found": found, "of": len(validation_pairs),
                  "evaluations_to_first": ev if found else None, "seconds_to_first": sec if found else None,
                  "per_set": [r[0] if r else None for r in runs]}
        stats["validations"].append(record)
        if replaces(record, stats["best_validation"], cfg.selection_alpha):
            stats["best_validation"] = record
            checkpoint(out / "best.pt")
        if cfg.keep_validated:
            (out / "validated").mkdir(exist_ok=True)
            checkpoint(out / "validated" / f"{stats['episodes']}.pt")
        return record

    def near_misses(ms, slot, table, n_obstacles):
        # a search with the current network on one of the batch's kits; each robot it evaluated, at each target of
        # the task, becomes an episode whose terminal reward is whether the robot reaches that target alone. Each is
        # evaluated again there: the search's verdicts stop at the first target missed, so they label few targets
        drawn = random_task(rng, cfg.validation_targets, n_obstacles)
        task = Task(drawn.targets, drawn.grid, w_joints=cfg.w_joints, w_mass=cfg.w_mass, restarts=cfg.ik_restarts)
        encoding_of(task, kind=buffer.encoding)  # one scene: encoded once, shared by its single-target tasks
        alone = [share_encodings(task, task.with_targets([t])) for t in task.targets]
        torque = "torque" in ms.checks
        net.eval()
        robots = env.searched_robots(task, ms, reg.searcher("best-first", probe=False, dives=cfg.validation_dives),
                                     evaluator_stack(reg, cfg.seed, torque),
                                     DQNHeuristic.with_network(net, config_blob), cfg.search_evaluations)
        net.train()
        singles = [(a, t) for a in robots for t in alone]
        if not singles:
            return
        results = evaluate([(a, t, torque) for a, t in singles])
        geometry = [None] * len(singles)
        if any(form):
            geometry = env.episode_geometry(store.gather(np.full(len(singles), slot)),
                                            np.repeat(table[None], len(singles), 0) if cfg.reach else None,
                                            [a.indices for a, _ in singles], [t.target_array[0] for _, t in singles],
                                            cfg.n_max, form)
        for (a, t), (feasible, _), g in zip(singles, results, geometry):
            buffer.add(slot, a.indices, t, float(feasible), g)
        stats["near_misses"] = stats.get("near_misses", 0) + len(singles)

    log_path = out / "log.csv"
    header = ["episodes", "seconds", "episodes_per_s", "mean_return", "reach_rate", "loss", "temperature", "scale",
              "buffer", "val_found", "val_evaluations_to_first", "val_seconds_to_first"]
    rows = []
    if resume and log_path.exists():  # rows past the checkpoint were logged by the killed run: drop them
        rows = [r for r in list(csv.reader(log_path.open()))[1:] if r and int(r[0]) <= stats["episodes"]]
    atomic_write(log_path, ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows))
    log = open(log_path, "a", newline="")
    writer = csv.writer(log)
    if not stats["validations"]:
        run_validation()  # the starting network's score: the baseline every checkpoint must beat

    t_start = time.perf_counter() - stats["seconds"]
    bar = tqdm(total=cfg.episodes, initial=stats["episodes"], disable=not progress, unit="ep", smoothing=0.05)
    next_val = (stats["episodes"] // cfg.validate_every + 1) * cfg.validate_every
    next_ckpt = (stats["episodes"] // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    loss_value = float("nan")

    def act(ep: int) -> Acted:
        scale = min(1.0, ep / cfg.curriculum_episodes) if cfg.curriculum_episodes else 1.0
        n_obstacles = int(round(scale * cfg.max_obstacles))
        frac = min(1.0, ep / max(cfg.temperature_episodes, 1))
        temperature = cfg.temperature_start * (cfg.temperature_end / cfg.temperature_start) ** frac

        # 1. act: catalogues, one arrangement per random task, some of them random robots of a random joint count
        kit_args = {arg: getattr(cfg, option) for option, arg in KIT_OPTIONS.items()}
        # the catalogue first (near misses are searched on batch_sets[0]), then the rehearsed random kits
        own = cfg.kits_per_batch if fixed is None else cfg.kits_per_batch - round(cfg.rehearsal * cfg.kits_per_batch)
        batch_sets = [fixed or random_kit(rng, f"kit-{store.count + k}", **kit_args) for k in range(own)] + \
            [random_kit(rng, f"kit-{store.count + k}", **kit_args) for k in range(own, cfg.kits_per_batch)]
        slots = [store.add(KitArrays.of(ms, cfg.w_joints, cfg.w_mass, cfg.max_modules, cfg.cost_cap))
                 for ms in batch_sets]
        which = rng.integers(0, len(batch_sets), cfg.episodes_per_batch)
        kit_slots = np.array([slots[k] for k in which])
        kit_table = np.stack([completion_tables(ms, cfg.max_modules) for ms in batch_sets])
        tables = kit_table[which] if cfg.reach else None
        workcells = cfg.workcell_share * scale
        if pool is not None:
            pool.refresh(rng, batch_sets, cfg.workcell_refresh)
        tasks = [env.episode_task(rng, n_obstacles, cfg, pool, workcells) for _ in range(cfg.episodes_per_batch)]
        seqs = env.rollout(net, store.gather(kit_slots), tasks, cfg.n_max, temperature, rng, torch, cfg.obstacles,
                           tables)
        share = cfg.random_robots_start + frac * (cfg.random_robots_end - cfg.random_robots_start)
        for k in np.flatnonzero(rng.random(len(seqs)) < share):
            most = int(kit_table[which[k], 0, 0, 1])  # the most joints the kit's robots hold
            if most >= 1:
                joints = int(rng.integers(1, min(7, most) + 1))
                seqs[k] = Completions.of(batch_sets[which[k]]).random_completion(rng, joints)

        # 2. evaluate every finished robot at its target in one batched call, started here and collected by `absorb`
        arrangements = [Arrangement(batch_sets[which[k]], seq) for k, seq in enumerate(seqs)]
        where = [k for k, a in enumerate(arrangements) if a.complete]
        results = evaluate.submit([(arrangements[k], tasks[k], "torque" in batch_sets[which[k]].checks)
                                   for k in where])
        return Acted(scale, n_obstacles, temperature, batch_sets, slots, which, kit_slots, kit_table, tables,
                     workcells, tasks, seqs, arrangements, where, results)

    def absorb(b: Acted):
        results = b.results()
        reach = np.zeros(len(b.seqs))
        for k, (feasible, _) in zip(b.where, results):
            reach[k] = float(feasible)

        # 3. store; HER and FK augmentation add targets each robot provably reaches
        penalty = store.gather(b.kit_slots).penalty
        returns = []
        episodes = []  # (episode of this batch, target task, terminal reward)
        for k, task in enumerate(b.tasks):
            terminal = reach[k] if k in b.where else -1.0
            episodes.append((k, task, terminal))
            returns.append(terminal - b.scale * penalty[k, list(b.seqs[k])].sum())
        for k, (feasible, q) in zip(b.where, results):
            robot, ms = Robot(b.arrangements[k]), b.batch_sets[b.which[k]]
            episodes += [(k, g_task, 1.0) for g_task in env.hindsight_tasks(
                robot, b.tasks[k], feasible, q, rng, cfg, b.n_obstacles, "torque" in ms.checks, pool, b.workcells)]
        ks = np.array([k for k, _, _ in episodes])
        geometry = evaluate.submit_geometry(store.gather(b.kit_slots[ks]), None if b.tables is None else b.tables[ks],
                                            [b.seqs[k] for k in ks], [g.target_array[0] for _, g, _ in episodes],
                                            cfg.n_max, form) if any(form) else lambda: [None] * len(episodes)

        def stored():  # once the geometry is in (on Ray: computed while the trainer learns), the batch is stored
            for (k, task, terminal), g in zip(episodes, geometry()):
                buffer.add(b.kit_slots[k], b.seqs[k], task, terminal, g)
            if cfg.search_every and (stats["episodes"] // cfg.episodes_per_batch) % cfg.search_every == 0:
                near_misses(b.batch_sets[0], b.slots[0], b.kit_table[0], b.n_obstacles)
            stats["episodes"] += len(b.seqs)
            bar.update(len(b.seqs))
        return returns, reach, stored

    def learn(scale: float):
        nonlocal loss_value
        # 4. learn: double DQN on sampled transitions, rewards rebuilt with the current curriculum scale
        if buffer.size >= cfg.batch_size and stats["episodes"] >= cfg.learning_starts:
            for _ in range(cfg.gradient_steps_per_batch):
                e, t = buffer.sample(rng, cfg.batch_size)
                kits = store.gather(buffer.kits[e])
                seq = buffer.seqs[e].astype(np.int64)
                L = buffer.lengths[e].astype(np.int64)
                action = seq[np.arange(len(e)), t]
                last_step = t == L - 1
                reward = -scale * kits.penalty[np.arange(len(e)), action] + np.where(last_step, buffer.reach[e], 0.0)
                targets, grids = buffer.targets[e], buffer.grids[e]
                here, after = (buffer.geometry[e, t], buffer.geometry[e, t + 1]) if any(form) else (None, None)
                free = buffer.clearance[e] if "clearance" in buffer.KEYS else None
                now = env.make_batch(torch, kits, seq, t, targets, grids, cfg.n_max, here, free)
                shared = now.shared(net)
                q_sa = now.q(net, shared).gather(1, torch.from_numpy(action)[:, None]).squeeze(1)
                with torch.no_grad():
                    nxt = env.make_batch(torch, kits, seq, t + 1, targets, grids, cfg.n_max, after, free)
                    mask = torch.from_numpy(np.ascontiguousarray(masks(kits, seq, t + 1)[:, :env.used_width(kits)]))
                    shared = None if shared is None else \
                        (tuple(c.detach() for c in shared[0]), shared[1].detach())  # the same kits and scenes
                    choice = masked(nxt.q(net, shared), mask).argmax(1, keepdim=True)
                    bootstrap = nxt.q(target_net).gather(1, choice).squeeze(1)
                    bootstrap = torch.where(torch.from_numpy(last_step) | ~mask.any(1), 0.0, bootstrap)
                    y = torch.from_numpy(reward.astype(np.float32)) + bootstrap
                    if cfg.lower_bound:
                        # the environment is deterministic, so the return the stored episode actually got from
                        # (s, a) on is a lower bound of Q*(s, a): it carries the terminal reward to the root at once.
                        # It learns single targets fast but makes Q optimistic on hard ones, so it is off by default
                        steps = np.arange(seq.shape[1])[None, :]
                        later = (steps >= t[:, None]) & (steps < L[:, None])
                        paid = (kits.penalty[np.arange(len(e))[:, None], np.maximum(seq, 0)] * later).sum(1)
                        y = torch.maximum(y, torch.from_numpy((buffer.reach[e] - scale * paid).astype(np.float32)))
                loss = torch.nn.functional.smooth_l1_loss(q_sa, y)
                optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
                optimizer.step()
                stats["gradient_steps"] += 1
                if stats["gradient_steps"] % cfg.target_sync == 0:
                    target_net.load_state_dict(net.state_dict())
            loss_value = float(loss.detach())

    # The batch acted last is evaluated (on Ray: by its workers) while the trainer learns from the batch before it,
    # one batch behind; that batch's geometry inputs are asked for first, so they come back during the same learning
    # steps and the batch is stored after them. The pipeline is empty whenever it validates or checkpoints, so a
    # resumed run starts from the state an uninterrupted one had there
    pending = None
    while True:
        acted = stats["episodes"] + (len(pending.seqs) if pending else 0)
        drain = pending is not None and (acted >= next_val or acted >= next_ckpt)
        out_of_time = cfg.minutes is not None and time.perf_counter() - t_start >= cfg.minutes * 60
        more = acted < cfg.episodes and not drain and not out_of_time
        if pending is None:
            if not more:
                break
            pending = act(acted)
            continue
        returns, reach, stored = absorb(pending)
        nxt = act(acted) if more else None
        learn(pending.scale)
        stored()
        temperature, scale = pending.temperature, pending.scale
        pending = nxt

        # 5. validate, checkpoint, log
        stats["seconds"] = time.perf_counter() - t_start
        val = None
        if stats["episodes"] >= next_val:
            val = run_validation()
            next_val += cfg.validate_every
        rate = stats["episodes"] / max(stats["seconds"], 1e-9)
        writer.writerow([stats["episodes"], f"{stats['seconds']:.1f}", f"{rate:.1f}", f"{np.mean(returns):.4f}",
                         f"{reach.mean():.3f}", f"{loss_value:.5f}", f"{temperature:.4f}", f"{scale:.3f}",
                         buffer.size] + ([val["found"], val["evaluations_to_first"] or "",
                                          "" if val["seconds_to_first"] is None else f"{val['seconds_to_first']:.2f}"]
                                         if val else ["", "", ""]))
        log.flush()
        if stats["episodes"] >= next_ckpt:
            save_last()
            next_ckpt += cfg.checkpoint_every
        best = stats["best_validation"]
        bar.set_postfix_str(f"{rate:.0f} ep/s, return {np.mean(returns):+.3f}, reach {reach.mean():.2f}, "
                            f"val {best['found']}/{len(validation_pairs)} in {best['evaluations_to_first'] or 0:.1f} ev")
    bar.close()
    stats["seconds"] = time.perf_counter() - t_start
    if stats["validations"][-1]["episodes"] != stats["episodes"]:  # the last network, unless just validated
        run_validation()
    save_last()
    log.close()
    summary = {"config": config_blob, "episodes": stats["episodes"], "gradient_steps": stats["gradient_steps"],
               "wall_seconds": stats["seconds"], "best_validation": stats["best_validation"],
               "validations": stats["validations"]}
    atomic_write(out / "training.json", json_text(summary))
    return summary
