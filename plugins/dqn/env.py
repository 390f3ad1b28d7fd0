"""The training environment of the universal network: catalogues, scenes, batched rollouts, replay, hindsight.

An episode is one catalogue (a fresh random kit, or the one catalogue being trained for), one scene (the protocol's
random voxels, random boxes of any size, thin boards included, or a workcell: a shelf, table, bins, wall or random
shapes) and one target; the agent appends modules until the
robot is complete, and the finished robot is evaluated at the target. Episodes are stored as module sequences with
the index of their catalogue in a `KitStore`; a transition is rebuilt from them when sampled.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from modsyn.occupancy import CLEARANCE_DIRECTIONS, clearance, encoding_of, share_encodings
from modsyn.search import Budget, search
from modsyn.task import Box, Grid, Target, Task, random_axis, random_task
from modsyn.workcell import FAMILIES, generate_workcell

from .features import FEATURES, KitArrays, masks
from .reach import geometry as geometry_of

GRID_SIZE = 2 * 125  # the two obstacle channels of modsyn.occupancy, flattened


# -- catalogues -----------------------------------------------------------------------------------------------------
class KitStore:
    """Catalogues as padded arrays in a ring; a kit's slot is reused only after every episode using it is gone (the
    replay buffer is a ring of the same age order, and the store holds more batches of kits than the buffer)."""

    def __init__(self, capacity: int, size: int):
        self.capacity, self.size, self.count = capacity, size, 0
        self.arrays = {
            "features": np.zeros((capacity, size, FEATURES), dtype=np.float32),
            "valid": np.zeros((capacity, size), dtype=bool),
            "follows": np.zeros((capacity, size, size), dtype=bool),
            "is_base": np.zeros((capacity, size), dtype=bool),
            "is_end_effector": np.zeros((capacity, size), dtype=bool),
            "penalty": np.zeros((capacity, size), dtype=np.float32),
            "n_max": np.zeros(capacity, dtype=np.int64),
            "torque": np.zeros(capacity, dtype=bool),
        }

    def add(self, kit: KitArrays) -> int:
        slot = self.count % self.capacity
        for f in fields(KitArrays):
            self.arrays[f.name][slot] = getattr(kit, f.name)
        self.count += 1
        return slot

    def gather(self, slots) -> KitArrays:
        return KitArrays(**{name: a[slots] for name, a in self.arrays.items()})

    def state(self) -> dict:
        return {f"kit_{k}": v for k, v in self.arrays.items()} | {"kit_count": np.array(self.count)}

    def load(self, d) -> None:
        for k in self.arrays:
            self.arrays[k][...] = d[f"kit_{k}"]
        self.count = int(d["kit_count"])


# -- scenes ---------------------------------------------------------------------------------------------------------
BASE_CLEARANCE = 0.15  # no obstacle within this distance of the base: it would collide in every configuration


def random_boxes(rng, count: int, target: np.ndarray) -> tuple[Box, ...]:
    """Boxes of random sizes in the network's workspace: half of them thin boards (1-5 cm thick) or posts, the rest
    blocks; none near the base, none holding the target."""
    boxes: list[Box] = []
    while len(boxes) < count:
        size = rng.uniform(0.05, 0.6, 3)
        if rng.random() < 0.5:
            size[int(rng.integers(3))] = rng.uniform(0.01, 0.05)
        center = rng.uniform(-0.75, 0.75, 3)
        box = Box(center, size)
        closest = np.clip(np.zeros(3), center - size / 2, center + size / 2)
        if np.linalg.norm(closest) < BASE_CLEARANCE or np.all(np.abs(target - center) <= size / 2 + 0.02):
            continue
        boxes.append(box)
    return tuple(boxes)


NEAR_SURFACE = (0.005, 0.06)  # m: how far outside an obstacle's face a near-surface target lies


def near_surface_target(rng, task: Task, tries: int = 20) -> Target | None:
    """A target just outside a face of one of the task's boxes (its voxels included): faces drawn by area, the point
    uniform on the face and `NEAR_SURFACE` outside it, the axis as the protocol's (`random_axis`). In the workspace
    targets are drawn from, clear of the base, inside no obstacle; None where the scene has no box or `tries` draws
    all fail.
    Uniform targets rarely fall there (one of a hundred training episodes within 6 cm of an obstacle), yet the
    benchmark's sets that every method misses have such a target (docs/any-kit.md, "Clearance")."""
    boxes = [o for o in task.obstacles if o.kind == "box"]
    for _ in range(tries if boxes else 0):
        box = boxes[int(rng.integers(len(boxes)))]
        size = np.asarray(box.size, dtype=float)
        areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
        axis = int(rng.choice(3, p=areas / areas.sum()))
        local = rng.uniform(-size / 2, size / 2)
        local[axis] = rng.choice([-1.0, 1.0]) * (size[axis] / 2 + rng.uniform(*NEAR_SURFACE))
        p = np.asarray(box.center) + np.asarray(box.rotation) @ local
        if np.any(np.abs(p) > 1.0) or np.linalg.norm(p) < BASE_CLEARANCE or inside_obstacle(task, p):
            continue
        return Target(p, random_axis(rng))
    return None


class WorkcellPool:
    """Scenes of the workcell families (`modsyn.workcell`: shelves, tables, bins, walls, random shapes), each with
    targets a witness arm of the episode's catalogue reaches. Building one takes 0.05-0.2 s, too long for every
    episode, so a pool is kept and a few scenes are replaced per batch."""

    def __init__(self, size: int, n_targets: int = 10, encoding: str = "overlap"):
        self.size, self.n_targets, self.encoding, self.tasks = size, n_targets, encoding, []
        self.refused = 0

    def refresh(self, rng, module_sets, count: int) -> None:
        for _ in range(count if len(self.tasks) >= self.size else self.size - len(self.tasks)):
            family = sorted(FAMILIES)[int(rng.integers(len(FAMILIES)))]
            ms = module_sets[int(rng.integers(len(module_sets)))]
            try:
                task = generate_workcell(family, rng, ms, n_targets=self.n_targets)
            except ValueError:  # a kit with no arm that suits the family: draw again next time
                continue
            except AssertionError:  # the generator's own final check refused the scene: never train on it
                self.refused += 1
                continue
            if len(self.tasks) < self.size:
                self.tasks.append(task)
            else:
                self.tasks[int(rng.integers(self.size))] = task

    def draw(self, rng) -> Task:
        """One of the pool's scenes with one of its targets."""
        task = self.tasks[int(rng.integers(len(self.tasks)))]
        encoding_of(task, kind=self.encoding)  # once per scene, shared by every episode drawn from it
        target = task.targets[int(rng.integers(len(task.targets)))]
        return share_encodings(task, Task((target,), Grid(), task.boxes, spheres=task.spheres, cylinders=task.cylinders))


def episode_task(rng, n_obstacles: int, cfg, pool: WorkcellPool | None = None, workcell_share: float = 0.0) -> Task:
    """One target in a protocol scene (random voxels), or, with probability `cfg.boxes_share`, among random boxes, or
    with probability `workcell_share`, a workcell scene of the pool with one of its targets. With probability
    `cfg.near_surface`, a protocol or box scene's target is moved just outside one of its obstacles' faces
    (`near_surface_target`)."""
    task = random_task(rng, 1, n_obstacles)
    u = rng.random()
    if pool is not None and pool.tasks and u < workcell_share:
        task = pool.draw(rng)  # its targets are a witness arm's: kept
    else:
        if u < workcell_share + cfg.boxes_share:
            p = task.targets[0].position
            count = int(rng.integers(0, n_obstacles // 2 + 1))  # the curriculum's obstacle count holds here too
            task = Task(task.targets, Grid(), random_boxes(rng, count, p))
        if cfg.near_surface and rng.random() < cfg.near_surface:
            near = near_surface_target(rng, task)
            task = task if near is None else Task((near,), task.grid, task.boxes)
    return share_encodings(task, Task(task.targets, task.grid, task.boxes, spheres=task.spheres,
                                      cylinders=task.cylinders, w_joints=cfg.w_joints, w_mass=cfg.w_mass,
                                      restarts=cfg.ik_restarts))


def searched_robots(task: Task, module_set, searcher, stack, heuristic, evaluations: int) -> list:
    """The complete robots a search evaluates on `task` within `evaluations` (not stopping at the first feasible
    one): the near misses of a search guided by the network, which episodes of random and relabelled robots rarely
    hold (docs/any-kit.md, "Where the time to first goes")."""
    seen: dict = {}
    search(task, module_set, searcher, stack, heuristic, Budget(None, evaluations),
           on_progress=lambda ctx: seen.setdefault("ctx", ctx))
    return list(seen["ctx"].cache) if seen else []


# -- replay ---------------------------------------------------------------------------------------------------------
class ReplayBuffer:
    """Episodes as (kit slot, module sequence, target, obstacle encoding, reached), and with `geometry` (a width),
    the geometry inputs (`reach.geometry`) of each of the episode's states, computed once when it is stored (float32:
    positions to a millimetre's fraction, which float16 would round to a millimetre); with `clearance`, the target's
    (`occupancy.clearance`)."""

    def __init__(self, capacity: int, n_max: int, encoding: str = "overlap", geometry: int = 0,
                 clearance: bool = False):
        self.encoding = encoding
        self.KEYS = ("kits", "seqs", "lengths", "targets", "grids", "reach") + (("geometry",) if geometry else ()) \
            + (("clearance",) if clearance else ())
        if geometry:
            self.geometry = np.zeros((capacity, n_max + 1, geometry), dtype=np.float32)
        if clearance:
            self.clearance = np.zeros((capacity, len(CLEARANCE_DIRECTIONS)), dtype=np.float32)
        self.kits = np.zeros(capacity, dtype=np.int64)
        self.seqs = np.full((capacity, n_max), -1, dtype=np.int16)
        self.lengths = np.zeros(capacity, dtype=np.int16)
        self.targets = np.zeros((capacity, 6), dtype=np.float32)
        self.grids = np.zeros((capacity, GRID_SIZE), dtype=np.float16)
        self.reach = np.zeros(capacity, dtype=np.float32)
        self.capacity, self.size, self.head = capacity, 0, 0

    def add(self, kit_slot: int, seq, task: Task, reach: float, geometry=None) -> None:
        i = self.head
        if geometry is not None:
            self.geometry[i, :len(geometry)] = geometry
        self.kits[i] = kit_slot
        self.seqs[i] = -1
        self.seqs[i, :len(seq)] = seq
        self.lengths[i] = len(seq)
        self.targets[i] = task.target_array[0]
        if "clearance" in self.KEYS:
            self.clearance[i] = clearance(task)[0]
        self.grids[i] = encoding_of(task, kind=self.encoding).reshape(-1)
        self.reach[i] = reach
        self.head = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng, k):
        e = rng.integers(0, self.size, k)
        t = (rng.random(k) * self.lengths[e]).astype(np.int64)  # a uniform step of each chosen episode
        return e, t

    def state(self) -> dict:
        return {key: getattr(self, key)[:self.size] for key in self.KEYS} | {"head": np.array(self.head)}

    def load(self, d) -> None:
        n = len(d["lengths"])
        for key in self.KEYS:
            getattr(self, key)[:n] = d[key]
        self.size, self.head = n, int(d["head"])


def episode_geometry(kits: KitArrays, tables, seqs, targets, n_max: int, form: tuple) -> list[np.ndarray]:
    """The geometry inputs (`reach.geometry` of a network's `form`: kinematics, reach, statics) of every state of each
    episode (lengths 0 .. len(seq)), in one batched call: `kits` and `tables` (E x LENGTHS x M x 3; None without
    reach inputs) hold each episode's catalogue, `targets` (E x 6) its target."""
    e = np.concatenate([np.full(len(s) + 1, k) for k, s in enumerate(seqs)])
    t = np.concatenate([np.arange(len(s) + 1) for s in seqs])
    padded = np.full((len(seqs), n_max), -1, dtype=np.int64)
    for k, s in enumerate(seqs):
        padded[k, :len(s)] = s
    rows = KitArrays(**{f.name: getattr(kits, f.name)[e] for f in fields(KitArrays)})
    last = padded[e, np.maximum(t - 1, 0)]
    # the targets as the buffer stores them (float32): which least-squares start wins, and so the pose the static
    # loads are taken in, can turn on the last bit
    x = geometry_of(sequence_features(rows, padded[e], t, n_max), t, last, np.asarray(targets, dtype=np.float32)[e],
                    None if tables is None else tables[e], *form)
    return np.split(x, np.cumsum([len(s) + 1 for s in seqs])[:-1])


def sequence_features(kits: KitArrays, seqs: np.ndarray, lengths: np.ndarray, n_max: int) -> np.ndarray:
    """B x n_max x F: the features of each arrangement's first `lengths` modules, zero rows after."""
    B = len(seqs)
    out = np.zeros((B, n_max, FEATURES), dtype=np.float32)
    steps = np.arange(seqs.shape[1])[None, :]
    rows, cols = np.nonzero(steps < lengths[:, None])
    out[rows, cols] = kits.features[rows, seqs[rows, cols]]
    return out


@dataclass
class Batch:
    """Network inputs of B states, as tensors; the module sequences too, for a one-hot network (one catalogue, whose
    module indices are its kit rows)."""
    sequence: object
    kit: object
    kit_valid: object
    torque: object
    target: object
    grid: object
    seqs: np.ndarray
    lengths: np.ndarray
    geometry: object = None  # B x `reach.geometry_width`, for a network with geometry inputs
    clearance: object = None  # B x 26 (`occupancy.clearance`), for a network that reads it

    def q(self, net, shared=None):
        """Q (B x M). `shared`: `self.shared(net)` of a batch of the same kits and scenes, computed before."""
        if net.architecture == "one-hot":
            return net(self.one_hot(net.n_max, net.n_modules), self.target, self.grid)
        if shared is None:
            return net(self.sequence, self.kit, self.kit_valid, self.torque, self.target, self.grid, self.geometry,
                       self.clearance)
        catalogue, grid_features = shared
        return net.scores(self.sequence, self.kit, self.kit_valid, self.torque, self.target, grid_features,
                          self.geometry, catalogue=catalogue, clearance=self.clearance)

    def shared(self, net):
        """What a universal network's scores take from the kits and the scenes alone (None for a one-hot one): a
        state and the state after it share them, so the learning step computes them once for both."""
        if net.architecture == "one-hot":
            return None
        return net.catalogue(self.kit, self.kit_valid), net.conv(self.grid)

    def one_hot(self, n_max: int, n_modules: int):
        """B x n_max x n_modules: row i one-hot over the i-th module, zero rows after the arrangement
        (`Arrangement.one_hot`)."""
        from .network import _torch
        out = np.zeros((len(self.seqs), n_max, n_modules), dtype=np.float32)
        steps = np.arange(self.seqs.shape[1])[None, :]
        rows, cols = np.nonzero(steps < self.lengths[:, None])
        out[rows, cols, self.seqs[rows, cols]] = 1.0
        return _torch().from_numpy(out)


def used_width(kits: KitArrays) -> int:
    """Columns of the padded catalogue arrays any of these catalogues uses: scoring the padding is wasted work."""
    return int(np.flatnonzero(kits.valid.any(0)).max()) + 1


def make_batch(torch, kits: KitArrays, seqs, lengths, targets, grids, n_max: int, geometry=None,
               clearance=None) -> Batch:
    m = used_width(kits)
    return Batch(torch.from_numpy(sequence_features(kits, seqs, lengths, n_max)),
                 torch.from_numpy(np.ascontiguousarray(kits.features[:, :m])),
                 torch.from_numpy(np.ascontiguousarray(kits.valid[:, :m])),
                 torch.from_numpy(kits.torque.astype(np.float32)),
                 torch.from_numpy(np.asarray(targets, dtype=np.float32)),
                 torch.from_numpy(np.asarray(grids, dtype=np.float32).reshape(-1, 2, 5, 5, 5)),
                 np.asarray(seqs), np.asarray(lengths),
                 None if geometry is None else torch.from_numpy(np.asarray(geometry, dtype=np.float32)),
                 None if clearance is None else torch.from_numpy(np.asarray(clearance, dtype=np.float32)))


def rollout(net, kits: KitArrays, tasks, n_max: int, temperature: float, rng, torch,
            encoding: str = "overlap", tables=None) -> list[tuple[int, ...]]:
    """Build one arrangement per (kit, task), all at once, sampling modules from softmax(Q / temperature); a network
    with reach inputs needs each episode's `reach.completion_tables` (`tables`, B x LENGTHS x M x 3)."""
    from .network import geometry_form, masked
    form = geometry_form(net)
    B = len(tasks)
    seqs = np.full((B, n_max), -1, dtype=np.int64)
    lengths = np.zeros(B, dtype=np.int64)
    done = np.zeros(B, dtype=bool)
    targets = np.array([t.target_array[0] for t in tasks], dtype=np.float32)
    grids = np.array([encoding_of(t, kind=encoding) for t in tasks])
    free = np.array([clearance(t)[0] for t in tasks]) if getattr(net, "clearance", False) else None
    with torch.no_grad():
        while not done.all():
            idx = np.flatnonzero(~done)
            sub = KitArrays(**{f.name: getattr(kits, f.name)[idx] for f in fields(KitArrays)})
            mask = masks(sub, seqs[idx], lengths[idx])[:, :used_width(sub)]
            geometry = None
            if any(form):
                geometry = geometry_of(sequence_features(sub, seqs[idx], lengths[idx], n_max), lengths[idx],
                                       seqs[idx, np.maximum(lengths[idx] - 1, 0)], targets[idx],
                                       None if tables is None else tables[idx], *form)
            q = make_batch(torch, sub, seqs[idx], lengths[idx], targets[idx], grids[idx], n_max, geometry,
                           None if free is None else free[idx]).q(net)
            logits = masked(q, torch.from_numpy(mask)) / max(temperature, 1e-6)
            choice = torch.distributions.Categorical(logits=logits).sample().numpy()
            seqs[idx, lengths[idx]] = choice
            lengths[idx] += 1
            finished = sub.is_end_effector[np.arange(len(idx)), choice] | (lengths[idx] >= sub.n_max)
            done[idx[finished]] = True
    return [tuple(int(m) for m in s[:n]) for s, n in zip(seqs, lengths)]


# -- hindsight ------------------------------------------------------------------------------------------------------
def inside_obstacle(task: Task, p) -> bool:
    return any(b.contains(p) for b in task.obstacles)


def reached_pose_targets(robot, task, q_list, torque: bool):
    """Targets the robot provably reaches in `task`'s obstacles: the tip pose at each collision-free (and, with
    torque limits, not overloaded) configuration whose tip lies outside every obstacle."""
    from modsyn.chain import within_torque_limits
    checker = robot.collision_checker_for(task)
    out = []
    for q in q_list:
        if checker.collides(q):
            continue
        if torque and not within_torque_limits(robot.gravity_torques(q, task.payload), robot.chain.peak_torque):
            continue
        T = robot.fk(q)
        if inside_obstacle(task, T[:3, 3]):
            continue
        out.append((Target(T[:3, 3], T[:3, 2]), q))
    return out


def hindsight_tasks(robot, task, feasible: bool, q_reached, rng, cfg, n_obstacles: int, torque: bool,
                    pool: WorkcellPool | None = None, workcell_share: float = 0.0) -> list[Task]:
    """Single-target tasks that `robot` provably reaches: HER, the pose a failed robot did reach in the episode's
    own obstacles; and FK augmentation, the tip poses of random joint angles in freshly drawn scenes."""
    out = []
    if robot.n_joints == 0:
        return out
    if cfg.her and not feasible:
        out += [share_encodings(task, Task((t,), task.grid, task.boxes, spheres=task.spheres,
                                           cylinders=task.cylinders, w_joints=task.w_joints, w_mass=task.w_mass))
                for t, _ in reached_pose_targets(robot, task, [q_reached], torque)]
    for _ in range(cfg.fk_targets):
        q = rng.uniform(robot.chain.lower, robot.chain.upper)
        tip = robot.fk(q)[:3, 3]
        scene = episode_task(rng, n_obstacles, cfg, pool, workcell_share)
        # the scene is drawn for its own target; keep it only where it leaves the tip free
        out += [share_encodings(scene, Task((t,), scene.grid, scene.boxes, spheres=scene.spheres,
                                            cylinders=scene.cylinders, w_joints=task.w_joints, w_mass=task.w_mass))
                for t, _ in reached_pose_targets(robot, scene, [q], torque)]
    return out
