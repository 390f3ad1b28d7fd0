"""The obstacle input of the learned heuristic: how much of each voxel of its workspace grid the obstacles fill.

The paper's network sees a 5 x 5 x 5 grid of 0.25 m voxels around the base, each 0 or 1. Sampling a task's obstacles
at voxel centres (what `Task.occupancy` does, for the networks trained that way) loses every obstacle thinner than a
voxel that misses a centre: a 2 cm shelf board vanishes, and targets between boards look unobstructed. This encoding
keeps every obstacle that meets the workspace, with two channels per voxel:

- `fraction`: the share of the voxel's volume inside obstacles, summed over obstacles and clipped to 1. Exact for
  boxes (and the grid's own voxels); estimated on a regular sub-grid of `SUBSAMPLES`^3 points for round shapes.
  Summing makes a box split into two adjoining boxes encode exactly as the whole box.
- `touched`: 1 where any obstacle overlaps the voxel with positive volume, else 0. A thin board crossing a voxel fills
  8 % of it, which a network can confuse with noise; this channel says plainly that the voxel holds something.

The grid is the network's (fixed: `NETWORK_GRID`), not the task file's, so every task, whatever its own voxel grid,
is seen through the same window. Obstacles outside the window are not seen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHANNELS = ("fraction", "touched")
SUBSAMPLES = 8  # per axis and voxel, for shapes without a closed-form overlap


@dataclass(frozen=True)
class VoxelGrid:
    origin: tuple[float, float, float] = (-0.625, -0.625, -0.625)
    voxel_size: float = 0.25
    shape: tuple[int, int, int] = (5, 5, 5)

    def lower_corners(self) -> np.ndarray:
        idx = np.stack(np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij"), -1)
        return np.asarray(self.origin) + idx * self.voxel_size


NETWORK_GRID = VoxelGrid()


def box_fraction(grid: VoxelGrid, lo, hi) -> np.ndarray:
    """Exact share of each voxel inside the axis-aligned box [lo, hi]."""
    lower = grid.lower_corners()
    s = grid.voxel_size
    overlap = np.clip(np.minimum(np.asarray(hi), lower + s) - np.maximum(np.asarray(lo), lower), 0.0, None)
    return overlap.prod(axis=-1) / s ** 3


def _subsample_points(grid: VoxelGrid) -> np.ndarray:
    """SUBSAMPLES^3 points per voxel at the centres of a regular sub-grid: shape (*grid.shape, K, 3)."""
    k = (np.arange(SUBSAMPLES) + 0.5) / SUBSAMPLES * grid.voxel_size
    sub = np.stack(np.meshgrid(k, k, k, indexing="ij"), -1).reshape(-1, 3)
    return grid.lower_corners()[..., None, :] + sub


def sphere_fraction(grid: VoxelGrid, center, radius: float) -> tuple[np.ndarray, np.ndarray]:
    pts = _subsample_points(grid)
    frac = (np.linalg.norm(pts - np.asarray(center), axis=-1) <= radius).mean(axis=-1)
    # exact touch test: the voxel's closest point to the centre lies strictly inside the sphere
    lower = grid.lower_corners()
    closest = np.clip(np.asarray(center), lower, lower + grid.voxel_size)
    touched = np.linalg.norm(closest - np.asarray(center), axis=-1) < radius
    return frac, touched


def cylinder_fraction(grid: VoxelGrid, center, axis, radius: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    pts = _subsample_points(grid) - np.asarray(center)
    along = pts @ a
    radial = np.linalg.norm(pts - along[..., None] * a, axis=-1)
    inside = (np.abs(along) <= length / 2) & (radial <= radius)
    frac = inside.mean(axis=-1)
    touched = frac > 0
    # a cylinder thinner than the sub-grid can slip between its points: test the voxel against the cylinder's
    # bounding box too, and count those voxels as touched (a conservative 'something is here')
    ext = np.abs(a) * length / 2 + radius * np.sqrt(np.clip(1 - a ** 2, 0, 1))
    touched |= box_fraction(grid, np.asarray(center) - ext, np.asarray(center) + ext) > 0
    return frac, touched


def obstacle_encoding(task, grid: VoxelGrid = NETWORK_GRID) -> np.ndarray:
    """float32 array (2, *grid.shape): channels `fraction` and `touched` of every obstacle of `task`.

    Reads the task's occupied voxels and boxes, and its spheres and cylinders where the task has them."""
    fraction = np.zeros(grid.shape)
    touched = np.zeros(grid.shape, dtype=bool)
    g = task.grid
    boxes = [(g.origin + np.asarray(v) * g.voxel_size, g.origin + (np.asarray(v) + 1) * g.voxel_size)
             for v in g.occupied]
    boxes += [(b.center - b.size / 2, b.center + b.size / 2) for b in task.boxes]
    for lo, hi in boxes:
        f = box_fraction(grid, lo, hi)
        fraction += f
        touched |= f > 0
    for s in getattr(task, "spheres", ()):
        f, t = sphere_fraction(grid, s.center, float(s.radius))
        fraction += f
        touched |= t
    for c in getattr(task, "cylinders", ()):
        f, t = cylinder_fraction(grid, c.center, getattr(c, "axis", (0.0, 0.0, 1.0)), float(c.radius),
                                 float(c.length))
        fraction += f
        touched |= t
    return np.stack([np.clip(fraction, 0.0, 1.0), touched.astype(float)]).astype(np.float32)


def encoding_of(task, grid: VoxelGrid = NETWORK_GRID) -> np.ndarray:
    """`obstacle_encoding`, computed once per task: the heuristic asks for it at every node it expands."""
    key = "_obstacle_encoding"
    cached = task.__dict__.get(key)
    if cached is None:
        cached = obstacle_encoding(task, grid)
        cached.setflags(write=False)
        task.__dict__[key] = cached
    return cached
