"""What the catalogue-agnostic network knows of a module: its features, never its index or its name.

A module enters the network as a vector of what it physically is, so that a catalogue the network never saw is read
with the same meaning, and permuting or renaming a catalogue's modules permutes (or keeps) the scores and changes
nothing else. `KitArrays` holds a whole catalogue as padded arrays, so that rollouts and losses over many catalogues at
once are a few array operations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from modsyn.bounds import Completions
from modsyn.module import KINDS
from modsyn.moduleset import next_mask

# kind one-hot | output translation (m) | output z and x axes | joint lower, upper (/pi) | peak torque (log10 Nm)
# | mass (kg) | centre of mass (m) | half extents of the collision shapes' bounding box (m)
FEATURES = len(KINDS) + 3 + 6 + 2 + 1 + 1 + 3 + 3
UNLIMITED_TORQUE = 3.0  # log10 of 1000 Nm: what an actuator without a stated limit is read as


def _shape_half_extents(module) -> np.ndarray:
    """Half extents, in the input frame, of the axis-aligned box around the module's collision shapes."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for s in module.shapes:
        s = s.bounding_box  # a mesh by the box around it
        R = s.origin.matrix[:3, :3]
        c = np.asarray(s.origin.xyz)
        ext = np.abs(R) @ s.half_extents
        lo, hi = np.minimum(lo, c - ext), np.maximum(hi, c + ext)
    if not module.shapes:
        return np.zeros(3)
    return (hi - lo) / 2


def module_features(module) -> np.ndarray:
    f = np.zeros(FEATURES, dtype=np.float32)
    f[KINDS.index(module.kind)] = 1.0
    k = len(KINDS)
    T = module.transform.matrix
    f[k:k + 3] = T[:3, 3]
    f[k + 3:k + 6] = T[:3, 2]
    f[k + 6:k + 9] = T[:3, 0]
    j = module.joint
    if j is not None:
        f[k + 9] = j.lower / math.pi
        f[k + 10] = j.upper / math.pi
        f[k + 11] = math.log10(j.peak_torque) if math.isfinite(j.peak_torque) else UNLIMITED_TORQUE
    f[k + 12] = module.mass
    f[k + 13:k + 16] = module.com
    f[k + 16:k + 19] = _shape_half_extents(module)
    return f


@dataclass(frozen=True)
class KitArrays:
    """One catalogue as arrays padded to `size` modules (rows past `len(ms)` are invalid)."""

    features: np.ndarray   # size x FEATURES
    valid: np.ndarray      # size: a real module
    follows: np.ndarray    # size x size: the connection rule
    is_base: np.ndarray
    is_end_effector: np.ndarray
    penalty: np.ndarray    # w_J [actuator] + w_M mass times `cost_scale`: eq. (7) without the curriculum scale
    n_max: int
    torque: bool           # the catalogue asks for the torque check

    @classmethod
    def of(cls, ms, w_joints: float, w_mass: float, size: int | None = None,
           cost_cap: float | None = None) -> "KitArrays":
        n = len(ms)
        size = size or n
        if n > size:
            raise ValueError(f"module set {ms.name} has {n} modules, more than the {size} this network stores")
        features = np.zeros((size, FEATURES), dtype=np.float32)
        features[:n] = [module_features(m) for m in ms.modules]

        def pad(a, dtype=bool):
            out = np.zeros(size, dtype=dtype)
            out[:n] = a
            return out
        follows = np.zeros((size, size), dtype=bool)
        follows[:n, :n] = ms.follows
        penalty = pad(cost_scale(ms, cost_cap, w_joints, w_mass) * (w_joints * ms.is_actuator + w_mass * ms.masses),
                      np.float32)
        return cls(features, pad(np.ones(n, dtype=bool)), follows, pad(ms.is_base), pad(ms.is_end_effector), penalty,
                   int(ms.n_max), "torque" in ms.checks)


def cost_scale(ms, cost_cap: float | None, w_joints: float, w_mass: float) -> float:
    """What a catalogue's module costs are multiplied by in the reward: 1, or less where its most expensive complete
    robot would cost more than `cost_cap` (None: never; eq. 7 as written).

    Reaching a target is worth 1, so on a kit whose reaching robots cost about 1 (heavy actuators: a 1.4 kg
    shoulder costs 0.165 per joint) failing cheaply earns as much as reaching, and the Q-function learns to build
    short arms that miss. Capping the costliest robot below 1 keeps every reaching robot worth more than every
    failing one, as the objective (6) has it (feasibility first), while costs still order the reaching ones."""
    if cost_cap is None:
        return 1.0
    most = Completions.of(ms).max_cost(w_joints, w_mass)
    return 1.0 if most <= cost_cap else float(cost_cap / most)


def masks(kits: "KitArrays", seqs: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The action mask (`modsyn.moduleset.next_mask`, the rule's home) of many arrangements of many catalogues:
    `kits` holds one catalogue per arrangement (arrays with a leading axis B), seqs is B x L padded with -1."""
    last = seqs[np.arange(len(seqs)), np.maximum(lengths - 1, 0)]
    return next_mask(kits.follows, kits.is_base, kits.is_end_effector, kits.n_max, last, lengths) & kits.valid
