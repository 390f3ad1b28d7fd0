"""The obstacle input of the learned heuristic: how much of each voxel of its workspace grid the obstacles fill.

The paper's network sees a 5 x 5 x 5 grid of 0.25 m voxels around the base, each 0 or 1. Sampling a task's obstacles
at voxel centres (what `Task.occupancy` does, for the networks trained that way) loses every obstacle thinner than a
voxel that misses a centre: a 2 cm shelf board vanishes, and targets between boards look unobstructed. This encoding
keeps every obstacle that meets the workspace, with two channels per voxel:

- `fraction`: the share of the voxel's volume inside obstacles, summed over obstacles and clipped to 1. Exact for
  axis-aligned boxes (and the grid's own voxels); estimated on a regular sub-grid of `SUBSAMPLES`^3 points for
  turned boxes, spheres and cylinders.
  Summing makes a box split into two adjoining boxes encode exactly as the whole box.
- `touched`: 1 where any obstacle overlaps the voxel with positive volume, else 0. A thin board crossing a voxel fills
  8 % of it, which a network can confuse with noise; this channel says plainly that the voxel holds something.
  Exact for every shape (coal's intersection test).

The grid is the network's (fixed: `NETWORK_GRID`), not the task file's, so every task, whatever its own voxel grid,
is seen through the same window. Obstacles outside the window are not seen.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

CHANNELS = ("fraction", "touched")
SUBSAMPLES = 12  # per axis and voxel, for shapes without a closed-form overlap


@dataclass(frozen=True)
class VoxelGrid:
    origin: tuple[float, float, float] = (-0.625, -0.625, -0.625)
    voxel_size: float = 0.25
    shape: tuple[int, int, int] = (5, 5, 5)

    def lower_corners(self) -> np.ndarray:
        """(*shape, 3) lower corners of the voxels (read-only: computed once per grid)."""
        return _lower_corners(self)


@functools.lru_cache(maxsize=4)
def _lower_corners(grid: VoxelGrid) -> np.ndarray:
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in grid.shape], indexing="ij"), -1)
    corners = np.asarray(grid.origin) + idx * grid.voxel_size
    corners.setflags(write=False)
    return corners


NETWORK_GRID = VoxelGrid()


def box_fraction(grid: VoxelGrid, lo, hi) -> np.ndarray:
    """Exact share of each voxel inside the axis-aligned box [lo, hi]."""
    lower = grid.lower_corners()
    s = grid.voxel_size
    overlap = np.clip(np.minimum(np.asarray(hi), lower + s) - np.maximum(np.asarray(lo), lower), 0.0, None)
    return overlap.prod(axis=-1) / s ** 3


@functools.lru_cache(maxsize=4)
def _subsample_points(grid: VoxelGrid) -> np.ndarray:
    """SUBSAMPLES^3 points per voxel at the centres of a regular sub-grid: shape (*grid.shape, K, 3)."""
    k = (np.arange(SUBSAMPLES) + 0.5) / SUBSAMPLES * grid.voxel_size
    sub = np.stack(np.meshgrid(k, k, k, indexing="ij"), -1).reshape(-1, 3)
    points = grid.lower_corners()[..., None, :] + sub
    points.setflags(write=False)  # shared by every call (cached)
    return points


def _touches(grid: VoxelGrid, obstacle, voxels) -> np.ndarray:
    """Exact intersection of each listed voxel with the obstacle's shape (coal), for shapes without closed forms."""
    import coal
    shape, s = obstacle.coal(), grid.voxel_size
    placement = coal.Transform3s(np.asarray(obstacle.rotation, dtype=float), np.asarray(obstacle.center, dtype=float))
    box = coal.Box(s, s, s)
    lower = grid.lower_corners()
    out = np.zeros(len(voxels), dtype=bool)
    for n, v in enumerate(voxels):
        at = coal.Transform3s(np.eye(3), lower[tuple(v)] + s / 2)
        result = coal.CollisionResult()
        out[n] = coal.collide(box, at, shape, placement, coal.CollisionRequest(), result) > 0
    return out


def shape_fraction(grid: VoxelGrid, obstacle) -> tuple[np.ndarray, np.ndarray]:
    """(fraction, touched) of any obstacle of the `modsyn.obstacles` interface (`contains`, `aabb`, `coal`):
    the fraction on a sub-grid of points, the touch test exact. Only voxels meeting its bounding box are tried."""
    lo, hi = obstacle.aabb()
    near = np.argwhere(box_fraction(grid, lo, hi) > 0)
    fraction = np.zeros(grid.shape)
    touched = np.zeros(grid.shape, dtype=bool)
    if len(near):
        # the exact touch test first: a voxel the shape does not meet holds none of its sample points, so only
        # the voxels it meets are sampled (a turned board's bounding box spans many voxels that it misses)
        near = near[_touches(grid, obstacle, near)]
        pts = _subsample_points(grid)[tuple(near.T)]
        inside = np.asarray(obstacle.contains(pts.reshape(-1, 3))).reshape(pts.shape[:2])
        fraction[tuple(near.T)] = inside.mean(axis=-1)
        touched[tuple(near.T)] = True
    return fraction, touched


def obstacle_encoding(task, grid: VoxelGrid = NETWORK_GRID) -> np.ndarray:
    """float32 array (2, *grid.shape): channels `fraction` and `touched` of every obstacle of `task`
    (`task.obstacles`: its occupied voxels, boxes, spheres and cylinders)."""
    fraction = np.zeros(grid.shape)
    touched = np.zeros(grid.shape, dtype=bool)
    for o in task.obstacles:
        if o.kind == "box" and np.allclose(o.rotation, np.eye(3)):
            f = box_fraction(grid, o.center - o.size / 2, o.center + o.size / 2)
            t = f > 0
        else:
            f, t = shape_fraction(grid, o)
        fraction += f
        touched |= t
    return np.stack([np.clip(fraction, 0.0, 1.0), touched.astype(float)]).astype(np.float32)


def centre_encoding(task, grid: VoxelGrid = NETWORK_GRID) -> np.ndarray:
    """The paper's reading in the same two channels: 1 where a voxel's centre lies inside an obstacle, else 0. Kept so
    that the two encodings can be compared by training the same network on each (docs/workcells.md)."""
    centres = grid.lower_corners() + grid.voxel_size / 2
    inside = np.zeros(grid.shape, dtype=bool)
    for o in task.obstacles:
        inside |= o.contains(centres)
    return np.stack([inside, inside]).astype(np.float32)


ENCODINGS = {"overlap": obstacle_encoding, "centres": centre_encoding}


def encoding_of(task, grid: VoxelGrid = NETWORK_GRID, kind: str = "overlap") -> np.ndarray:
    """The encoding `kind` of `task`'s obstacles, computed once per task: the heuristic asks for it at every node it
    expands."""
    key = f"{_CACHE}:{kind}:{grid!r}"
    cached = task.__dict__.get(key)
    if cached is None:
        cached = ENCODINGS[kind](task, grid)
        cached.setflags(write=False)
        task.__dict__[key] = cached
    return cached


_CACHE = "_obstacle_encoding"


def share_encodings(source, task):
    """`task`, which has `source`'s obstacles, takes the encodings already computed for `source`: training draws many
    single-target tasks from one scene, and a turned box costs ~10 ms to encode."""
    for key, value in source.__dict__.items():
        if key.startswith(_CACHE):
            task.__dict__[key] = value
    return task


# -- clearance: what the grid cannot say about a target ---------------------------------------------------------------
# A target 1.4 cm under a voxel looks, on the network's 0.25 m grid, like one 20 cm beside it: both are next to an
# occupied voxel, but only a tool coming from below reaches the first, and such targets are where searches got stuck
# (docs/any-kit.md, "Clearance"). So a network may also read, per target, how far it is free along fixed directions.

CLEARANCE_DIRECTIONS = np.array([d for d in np.ndindex(3, 3, 3) if d != (1, 1, 1)], dtype=float) - 1.0
CLEARANCE_DIRECTIONS /= np.linalg.norm(CLEARANCE_DIRECTIONS, axis=1, keepdims=True)
CLEARANCE_DIRECTIONS.setflags(write=False)  # the 26 directions to a cube's faces, edges and corners
CLEARANCE_RANGE = 0.3   # m: a little more than a voxel; farther, the grid sees the obstacle
CLEARANCE_STEP = 0.005  # m between the points tried along each direction


def clearance(task) -> np.ndarray:
    """float32 (N_T, 26): for each target of `task` and each of `CLEARANCE_DIRECTIONS` (in the task's frame), the free
    length from the target along that direction before the first point inside an obstacle, as a share of
    `CLEARANCE_RANGE` (1: free all the way; 0: the target itself is inside). Points are tried every
    `CLEARANCE_STEP`, so a length is known to that step (rounded down). Computed once per task."""
    cached = task.__dict__.get(_CLEARANCE)
    if cached is not None:
        return cached
    targets = np.asarray(task.target_array, dtype=float)[:, :3].reshape(-1, 3)
    steps = np.arange(int(round(CLEARANCE_RANGE / CLEARANCE_STEP)) + 1) * CLEARANCE_STEP  # 0 (the target) .. range
    # points[t, d, s] = target t + steps[s] * direction d
    points = targets[:, None, None, :] + CLEARANCE_DIRECTIONS[None, :, None, :] * steps[None, None, :, None]
    blocked = np.zeros(points.shape[:3], dtype=bool)
    for o in task.obstacles:
        lo, hi = o.aabb()
        near = np.flatnonzero(np.all((targets > lo - CLEARANCE_RANGE) & (targets < hi + CLEARANCE_RANGE), axis=1))
        if len(near):
            pts = points[near].reshape(-1, 3)
            blocked[near] |= np.asarray(o.contains(pts), dtype=bool).reshape(len(near), *points.shape[1:3])
    # the first blocked step along each direction; the target inside an obstacle blocks every direction at step 0
    first = np.where(blocked.any(-1), blocked.argmax(-1), len(steps))
    free = np.where(first == len(steps), CLEARANCE_RANGE, steps[np.maximum(first - 1, 0)])
    free = np.where(first == 0, 0.0, free)
    out = (free / CLEARANCE_RANGE).astype(np.float32)
    out.setflags(write=False)
    task.__dict__[_CLEARANCE] = out
    return out


_CLEARANCE = "_clearance"
