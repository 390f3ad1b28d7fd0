"""Training of the `dqn` heuristic, top to bottom (sections 3.1-3.2 of the paper).

Each iteration: sample a batch of episodes (a random target and obstacle grid each), build one arrangement per
episode by Boltzmann exploration over the masked Q-values, evaluate all finished robots in one batched IK call, store
the episodes, add hindsight (HER) and FK-augmented copies whose targets the robot provably reaches, then take double-DQN
gradient steps on transitions sampled from the replay buffer. Optionally (`lower_bound`) each target is at least the
return its episode actually got: in this deterministic environment that return is a lower bound of Q*, so a reached
target informs every earlier step at once. It learns single targets about ten times faster, but it also makes Q
optimistic on hard targets, which flattens the sum over targets that search ranks by (hebi-11, 15k episodes: 0/6
validation sets solved with it, 5/6 without), so it is off by default. Every so often the whole graph search (best-first + this
network) runs on fixed validation tasks; its score picks the checkpoint kept.

Rewards (eq. 7-8), gamma = 1: adding module m gives -scale * (w_J N_J(m) + w_M M(m)); the end-effector adds
reach(A', T) in {0, 1}. The curriculum `scale` and the number of obstacles grow from 0 to full over the first
`curriculum_episodes`. Rewards are recomputed from the stored module sequence with the current scale when sampled,
so old and new experience agree.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from modsyn.arrangement import Arrangement, random_arrangement
from modsyn.evaluation import EvaluatorStack
from modsyn.registry import registry
from modsyn.robot import Robot
from modsyn.search import Budget, search
from modsyn.task import Grid, Target, Task, random_task


@dataclass
class Config:
    module_set: str = "hebi-11"
    episodes: int = 300_000          # stop after this many episodes ...
    minutes: float | None = None     # ... or after this much wall time
    seed: int = 0
    episodes_per_batch: int = 64     # stepped and evaluated together
    ik_restarts: int = 8             # restarts per training target
    buffer_episodes: int = 200_000   # replay buffer size (episodes; each holds up to n_max transitions)
    batch_size: int = 256
    learning_rate: float = 5e-4
    gradient_steps_per_batch: int = 8
    target_sync: int = 250           # gradient steps between target-network copies
    temperature_start: float = 0.3   # Boltzmann exploration on Q (Q is on the scale of the reward, ~[-1, 1])
    temperature_end: float = 0.02
    temperature_episodes: int = 60_000
    random_robots_start: float = 0.5  # share of episodes that build a random arrangement of 1..7 joints instead:
    random_robots_end: float = 0.1    # exploration alone rarely builds long arms, and far targets need them
    curriculum_episodes: int = 20_000
    max_obstacles: int = 10
    her: bool = True
    lower_bound: bool = False         # targets at least the return the stored episode got (see step 4)
    fk_targets: int = 2              # FK-augmented targets per finished robot
    w_joints: float = 0.025
    w_mass: float = 0.1
    hidden: int = 256
    channels: int = 8
    validation_count: int = 6
    validation_targets: int = 10
    validation_seed: int = 2020
    validation_evaluations: int = 20  # budget of each validation search: evaluations ...
    validation_seconds: float = 10.0  # ... and time (a poor network may expand many nodes between evaluations)
    validate_every: int = 5_000       # episodes
    checkpoint_every: int = 2_000     # episodes
    torque: bool | None = None        # torque evaluator in the loop (default: when the set's name says so)


# -- the environment: random tasks, batched rollouts, batched evaluation ------------------------------------------
def random_grid(rng, max_obstacles: int, keep_free) -> Grid:
    grid = Grid()
    free = [v for v in np.ndindex(*grid.shape) if v not in keep_free]
    k = int(rng.integers(0, max_obstacles + 1)) if max_obstacles > 0 else 0
    chosen = tuple(free[i] for i in rng.choice(len(free), size=k, replace=False)) if k else ()
    return Grid(grid.origin, grid.voxel_size, grid.shape, chosen)


def random_episode_task(rng, max_obstacles: int, cfg: Config) -> Task:
    while True:
        p, n = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        if np.linalg.norm(n) > 1e-3:
            break
    base_voxel = Grid().voxel_of(np.zeros(3))
    grid = random_grid(rng, max_obstacles, {base_voxel, Grid().voxel_of(p)})
    return Task((Target(p, n),), grid, w_joints=cfg.w_joints, w_mass=cfg.w_mass, restarts=cfg.ik_restarts)


class Tables:
    """Per-module arrays the vectorised rollouts and losses need (masks, penalties)."""

    def __init__(self, ms, cfg: Config):
        self.ms = ms
        self.n, self.n_max = len(ms), ms.n_max
        self.penalty = cfg.w_joints * ms.is_actuator + cfg.w_mass * ms.masses  # eq. (7) without the scale
        follow = ms.follows & ~ms.is_base[None, :]
        follow[ms.is_end_effector] = False
        self.follow = follow

    def masks(self, seqs: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """valid_next() of many arrangements at once (seqs padded with -1)."""
        last = seqs[np.arange(len(seqs)), np.maximum(lengths - 1, 0)]
        m = self.follow[np.maximum(last, 0)].copy()
        m[lengths == 0] = self.ms.is_base
        m[lengths == self.n_max - 1] &= self.ms.is_end_effector
        m[lengths >= self.n_max] = False
        return m

    def one_hot(self, seqs: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        x = np.zeros((len(seqs), self.n_max, self.n), dtype=np.float32)
        rows, cols = np.nonzero(np.arange(self.n_max)[None, :] < lengths[:, None])
        x[rows, cols, seqs[rows, cols]] = 1.0
        return x


class ReplayBuffer:
    """Episodes as module sequences; a transition is (episode, step) and is rebuilt when sampled."""

    def __init__(self, capacity: int, n_max: int, grid_size: int):
        self.seqs = np.full((capacity, n_max), -1, dtype=np.int16)
        self.lengths = np.zeros(capacity, dtype=np.int16)
        self.targets = np.zeros((capacity, 6), dtype=np.float32)
        self.grids = np.zeros((capacity, grid_size), dtype=np.uint8)
        self.reach = np.zeros(capacity, dtype=np.float32)
        self.capacity, self.size, self.head = capacity, 0, 0

    def add(self, seq, target, grid, reach):
        i = self.head
        self.seqs[i] = -1
        self.seqs[i, :len(seq)] = seq
        self.lengths[i] = len(seq)
        self.targets[i] = target
        self.grids[i] = grid.reshape(-1)
        self.reach[i] = reach
        self.head = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng, k):
        e = rng.integers(0, self.size, k)
        t = (rng.random(k) * self.lengths[e]).astype(np.int64)  # a uniform step of each chosen episode
        return e, t

    def state(self) -> dict:
        n = self.size
        return {"seqs": self.seqs[:n], "lengths": self.lengths[:n], "targets": self.targets[:n],
                "grids": self.grids[:n], "reach": self.reach[:n], "head": self.head}

    def load(self, d):
        n = len(d["lengths"])
        for key in ("seqs", "lengths", "targets", "grids", "reach"):
            getattr(self, key)[:n] = d[key]
        self.size, self.head = n, int(d["head"])


def rollout(net, tables: Tables, tasks, temperature: float, rng, torch) -> list[tuple[int, ...]]:
    """Build one arrangement per task, all at once, sampling modules from softmax(Q / temperature)."""
    from .heuristic import masked
    B = len(tasks)
    seqs = np.full((B, tables.n_max), -1, dtype=np.int64)
    lengths = np.zeros(B, dtype=np.int64)
    done = np.zeros(B, dtype=bool)
    targets = torch.from_numpy(np.array([t.target_array[0] for t in tasks], dtype=np.float32))
    grids = torch.from_numpy(np.array([t.occupancy() for t in tasks]))
    with torch.no_grad():
        while not done.all():
            idx = np.flatnonzero(~done)
            mask = tables.masks(seqs[idx], lengths[idx])
            q = net(torch.from_numpy(tables.one_hot(seqs[idx], lengths[idx])), targets[idx], grids[idx])
            logits = masked(q, torch.from_numpy(mask)) / max(temperature, 1e-6)
            choice = torch.multinomial(torch.softmax(logits, dim=1), 1).squeeze(1).numpy() if temperature > 0 \
                else logits.argmax(1).numpy()
            seqs[idx, lengths[idx]] = choice
            lengths[idx] += 1
            done[idx] = tables.ms.is_end_effector[choice] | (lengths[idx] >= tables.n_max)
    return [tuple(s[:l]) for s, l in zip(seqs, lengths)]


def max_joint_count(ms) -> int:
    """Most actuators an arrangement of the set can hold within n_max (longest actuator path, by DP)."""
    best = np.where(ms.is_base, 0, -10**9).astype(np.int64)
    most = 0
    for _ in range(ms.n_max - 1):
        nxt = np.full(len(ms), -10**9, dtype=np.int64)
        for i in np.flatnonzero(best > -10**9):
            for j in np.flatnonzero(ms.follows[i]):
                nxt[j] = max(nxt[j], best[i] + int(ms.is_actuator[j]))
        most = max(most, int(nxt[ms.is_end_effector].max(initial=-1)))
        best = nxt
    return max(most, 1)


def reached_pose_targets(robot, task, q_list, torque: bool):
    """Targets the robot provably reaches in `task`'s obstacles: the tip pose at each collision-free (and, with
    torque limits, not overloaded) configuration, its voxel free."""
    checker = robot.collision_checker_for(task)
    out = []
    for q in q_list:
        if checker.collides(q):
            continue
        if torque and np.any(np.abs(robot.gravity_torques(q, task.payload)) > robot.chain.peak_torque):
            continue
        T = robot.fk(q)
        v = task.grid.voxel_of(T[:3, 3])
        if v is not None and v in task.grid.occupied:
            continue
        out.append((Target(T[:3, 3], T[:3, 2]), q))
    return out


def hindsight_tasks(robot, task, evaluation, rng, cfg: Config, n_obstacles: int, torque: bool) -> list[Task]:
    """Single-target tasks that `robot` provably reaches (collision-free, torque within limits, target voxel free):
    HER, the pose a failed robot did reach in the episode's own obstacles; and FK augmentation, the tip poses of
    random joint angles in freshly drawn obstacle grids."""
    out = []
    if robot.n_joints == 0:
        return out
    if cfg.her and not evaluation.feasible:
        q = evaluation.targets[0].joint_angles
        out += [Task((t,), task.grid, w_joints=task.w_joints, w_mass=task.w_mass)
                for t, _ in reached_pose_targets(robot, task, [q], torque)]
    base_voxel = Grid().voxel_of(np.zeros(3))
    for _ in range(cfg.fk_targets):
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
        tip = robot.fk(q)[:3, 3]
        grid = random_grid(rng, n_obstacles, {base_voxel, Grid().voxel_of(tip)})
        probe = Task((Target(tip, [0, 0, 1]),), grid)
        out += [Task((t,), grid, w_joints=task.w_joints, w_mass=task.w_mass)
                for t, _ in reached_pose_targets(robot, probe, [q], torque)]
    return out


def validation_set(seed: int, count: int, n_targets: int, max_obstacles: int) -> list[Task]:
    """The task sets a run is validated on; the recorded seed regenerates them."""
    rng = np.random.default_rng(seed)
    return [random_task(rng, n_targets, max_obstacles, name=f"validation-{i}") for i in range(count)]


def evaluator_stack(reg, seed: int, torque: bool) -> EvaluatorStack:
    return EvaluatorStack([reg.evaluator("casadi-ik", seed=seed)] + ([reg.evaluator("torque")] if torque else []))


def validate(heuristic, ms, stack_factory, tasks, evaluations: int, seconds: float):
    """The graph search on the validation tasks: (sets solved, mean evaluations to first, mean seconds to first)."""
    found, evals, secs = 0, [], []
    for task in tasks:
        res = search(task, ms, registry().searcher("best-first"), stack_factory(), heuristic,
                     Budget(seconds, evaluations))
        if res.first_feasible:
            found += 1
            evals.append(res.first_feasible.evaluations)
            secs.append(res.first_feasible.seconds)
    return found, (float(np.mean(evals)) if evals else math.inf), (float(np.mean(secs)) if secs else math.inf)


# -- training -----------------------------------------------------------------------------------------------------
def train(module_set="hebi-11", out: str | Path = "dqn-run", episodes: int | None = None,
          minutes: float | None = None, resume: bool = False, seed: int = 0, progress: bool = True,
          validation_tasks: list | None = None, **overrides) -> dict:
    """Train for `module_set` (a name or a ModuleSet) into `out`; returns the summary written to training.json.

    `validation_tasks` replaces the generated validation set (e.g. tasks known to be feasible for a small set)."""
    import torch
    from tqdm import tqdm

    from .heuristic import DQNHeuristic, build_network, masked, save_checkpoint

    ms = module_set if not isinstance(module_set, str) else None
    cfg = Config(module_set=module_set if ms is None else ms.name, seed=seed, minutes=minutes, **overrides)
    if episodes is not None:
        cfg.episodes = episodes
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reg = registry()
    if ms is None:
        ms = reg.module_set(cfg.module_set)
    torque = cfg.torque if cfg.torque is not None else "torque" in ms.name
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)  # small networks: threads cost more than they give, and IK wants the other core
    rng = np.random.default_rng(cfg.seed)
    tables = Tables(ms, cfg)
    max_joints = max_joint_count(ms)

    def make_stack():
        return evaluator_stack(reg, cfg.seed, torque)

    net = build_network(ms.n_max, len(ms), (5, 5, 5), cfg.hidden, cfg.channels)
    target_net = build_network(ms.n_max, len(ms), (5, 5, 5), cfg.hidden, cfg.channels)
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)
    buffer = ReplayBuffer(cfg.buffer_episodes, ms.n_max, 125)
    stats = {"episodes": 0, "gradient_steps": 0, "seconds": 0.0, "best_validation": None, "validations": []}
    config_blob = {**asdict(cfg), "modules": list(ms.names), "n_max": ms.n_max, "grid_shape": [5, 5, 5],
                   "torque": torque}

    last = out / "last.pt"
    if resume and last.exists():
        blob = torch.load(last, map_location="cpu", weights_only=False)
        net.load_state_dict(blob["state_dict"])
        target_net.load_state_dict(blob["target_state_dict"])
        optimizer.load_state_dict(blob["optimizer"])
        stats = blob["stats"]
        rng = np.random.default_rng([cfg.seed, stats["episodes"]])  # a fresh stream, not the killed run's
        buf = out / "buffer.npz"
        if buf.exists():
            buffer.load(dict(np.load(buf)))
    else:
        target_net.load_state_dict(net.state_dict())

    heuristic = DQNHeuristic.with_network(net, ms)
    val_tasks = validation_tasks or validation_set(cfg.validation_seed, cfg.validation_count, cfg.validation_targets,
                                                   cfg.max_obstacles)

    def checkpoint(path, extra=None):
        save_checkpoint(path, net, config_blob, {"stats": stats, **(extra or {})})

    def save_last():
        save_checkpoint(last, net, config_blob, {"stats": stats, "target_state_dict": target_net.state_dict(),
                                                 "optimizer": optimizer.state_dict()})
        tmp = out / "buffer.tmp.npz"
        np.savez(tmp, **buffer.state())
        tmp.replace(out / "buffer.npz")

    def run_validation():
        net.eval()
        found, ev, sec = validate(heuristic, ms, make_stack, val_tasks, cfg.validation_evaluations,
                                  cfg.validation_seconds)
        net.train()
        score = (found, -ev)
        record = {"episodes": stats["episodes"], "found": found, "of": len(val_tasks),
                  "evaluations_to_first": ev, "seconds_to_first": sec}
        stats["validations"].append(record)
        best = stats["best_validation"]
        if best is None or score > (best["found"], -best["evaluations_to_first"]):
            stats["best_validation"] = record
            checkpoint(out / "best.pt")
        return record

    log_path = out / "log.csv"
    new_log = not (resume and log_path.exists())
    log = open(log_path, "a", newline="")
    writer = csv.writer(log)
    if new_log:
        writer.writerow(["episodes", "seconds", "episodes_per_s", "mean_return", "reach_rate", "loss", "temperature",
                         "scale", "buffer", "val_found", "val_evaluations_to_first", "val_seconds_to_first"])
    if not stats["validations"]:
        run_validation()  # the untrained network's score: the baseline every checkpoint must beat

    t_start = time.perf_counter() - stats["seconds"]
    bar = tqdm(total=cfg.episodes, initial=stats["episodes"], disable=not progress, unit="ep", smoothing=0.05)
    next_val = (stats["episodes"] // cfg.validate_every + 1) * cfg.validate_every
    next_ckpt = (stats["episodes"] // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    loss_value = float("nan")
    while stats["episodes"] < cfg.episodes:
        if cfg.minutes is not None and time.perf_counter() - t_start >= cfg.minutes * 60:
            break
        ep = stats["episodes"]
        scale = min(1.0, ep / max(cfg.curriculum_episodes, 1))
        n_obstacles = int(round(scale * cfg.max_obstacles))
        frac = min(1.0, ep / max(cfg.temperature_episodes, 1))
        temperature = cfg.temperature_start * (cfg.temperature_end / cfg.temperature_start) ** frac

        # 1. act: one arrangement per random task, some of them random robots of a random joint count
        tasks = [random_episode_task(rng, n_obstacles, cfg) for _ in range(cfg.episodes_per_batch)]
        seqs = rollout(net, tables, tasks, temperature, rng, torch)
        share = cfg.random_robots_start + frac * (cfg.random_robots_end - cfg.random_robots_start)
        for k in np.flatnonzero(rng.random(len(seqs)) < share):
            seqs[k] = random_arrangement(ms, rng, int(rng.integers(1, max_joints + 1))).indices

        # 2. evaluate every finished robot at its target in one batched call
        pairs, where = [], []
        for k, (seq, task) in enumerate(zip(seqs, tasks)):
            a = Arrangement(ms, seq)
            if a.complete:
                pairs.append((Robot(a), task))
                where.append(k)
        results = make_stack().evaluate_many(pairs) if pairs else []
        reach = np.zeros(len(seqs))
        for k, ev in zip(where, results):
            reach[k] = float(ev.feasible)

        # 3. store; HER and FK augmentation add targets each robot provably reaches
        returns = []
        for k, (seq, task) in enumerate(zip(seqs, tasks)):
            complete = k in where
            terminal = reach[k] if complete else -1.0
            buffer.add(seq, task.target_array[0], task.occupancy(), terminal)
            returns.append(terminal - scale * tables.penalty[list(seq)].sum())
        for (robot, task), ev in zip(pairs, results):
            for g_task in hindsight_tasks(robot, task, ev, rng, cfg, n_obstacles, torque):
                buffer.add(robot.arrangement.indices, g_task.target_array[0], g_task.occupancy(), 1.0)
        stats["episodes"] += len(seqs)
        bar.update(len(seqs))

        # 4. learn: double DQN on sampled transitions, rewards rebuilt with the current curriculum scale
        if buffer.size >= cfg.batch_size:
            for _ in range(cfg.gradient_steps_per_batch):
                e, t = buffer.sample(rng, cfg.batch_size)
                seq = buffer.seqs[e].astype(np.int64)
                L = buffer.lengths[e].astype(np.int64)
                action = seq[np.arange(len(e)), t]
                last_step = t == L - 1
                reward = -scale * tables.penalty[action] + np.where(last_step, buffer.reach[e], 0.0)

                def episode_return(seq, L, t):
                    steps = np.arange(seq.shape[1])[None, :]
                    later = (steps >= t[:, None]) & (steps < L[:, None])
                    return buffer.reach[e] - scale * (tables.penalty[np.maximum(seq, 0)] * later).sum(1)
                tgt = torch.from_numpy(buffer.targets[e])
                grid = torch.from_numpy(buffer.grids[e].reshape(-1, 5, 5, 5).astype(np.float32))
                q = net(torch.from_numpy(tables.one_hot(seq, t)), tgt, grid)
                q_sa = q.gather(1, torch.from_numpy(action)[:, None]).squeeze(1)
                with torch.no_grad():
                    nxt = torch.from_numpy(tables.one_hot(seq, t + 1))
                    mask = torch.from_numpy(tables.masks(seq, t + 1))
                    choice = masked(net(nxt, tgt, grid), mask).argmax(1, keepdim=True)
                    bootstrap = target_net(nxt, tgt, grid).gather(1, choice).squeeze(1)
                    bootstrap = torch.where(torch.from_numpy(last_step) | ~mask.any(1), 0.0, bootstrap)
                    y = torch.from_numpy(reward.astype(np.float32)) + bootstrap
                    if cfg.lower_bound:
                        # the environment is deterministic, so the return the stored episode actually got from
                        # (s, a) on is a lower bound of Q*(s, a): it carries the terminal reward to the root at once
                        y = torch.maximum(y, torch.from_numpy(episode_return(seq, L, t).astype(np.float32)))
                loss = torch.nn.functional.smooth_l1_loss(q_sa, y)
                optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
                optimizer.step()
                stats["gradient_steps"] += 1
                if stats["gradient_steps"] % cfg.target_sync == 0:
                    target_net.load_state_dict(net.state_dict())
            loss_value = float(loss.detach())

        # 5. validate, checkpoint, log
        stats["seconds"] = time.perf_counter() - t_start
        val = None
        if stats["episodes"] >= next_val:
            val = run_validation()
            next_val += cfg.validate_every
        if stats["episodes"] >= next_ckpt:
            save_last()
            next_ckpt += cfg.checkpoint_every
        rate = stats["episodes"] / max(stats["seconds"], 1e-9)
        writer.writerow([stats["episodes"], f"{stats['seconds']:.1f}", f"{rate:.1f}", f"{np.mean(returns):.4f}",
                         f"{reach.mean():.3f}", f"{loss_value:.5f}", f"{temperature:.4f}", f"{scale:.3f}",
                         buffer.size] + ([val["found"], val["evaluations_to_first"], f"{val['seconds_to_first']:.2f}"]
                                         if val else ["", "", ""]))
        best = stats["best_validation"]
        bar.set_postfix_str(f"{rate:.0f} ep/s, return {np.mean(returns):+.3f}, reach {reach.mean():.2f}, "
                            f"val {best['found']}/{len(val_tasks)} in {best['evaluations_to_first']:.1f} ev")
        log.flush()
    bar.close()
    stats["seconds"] = time.perf_counter() - t_start
    run_validation()
    save_last()
    log.close()
    summary = {"config": config_blob, "episodes": stats["episodes"], "gradient_steps": stats["gradient_steps"],
               "wall_seconds": stats["seconds"], "best_validation": stats["best_validation"],
               "validations": stats["validations"]}
    (out / "training.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    return summary
