"""Arrangements: ordered sequences of modules from one catalogue, starting with a base."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Iterable

import numpy as np

from .moduleset import ModuleSet, next_mask

SEPARATOR = " > "


@dataclass(frozen=True, eq=False)
class Arrangement:
    """An immutable module sequence. Equal arrangements (same catalogue, same modules) hash alike.

    The empty arrangement is the root of the search tree; `valid_next()` is the action mask: which modules may be
    appended so that the sequence stays buildable and can still be completed within `n_max` modules.
    """

    module_set: ModuleSet
    indices: tuple[int, ...] = ()

    def __post_init__(self):
        idx = tuple(int(i) for i in self.indices)
        object.__setattr__(self, "indices", idx)
        ms = self.module_set
        if len(idx) > ms.n_max:
            raise ValueError(f"arrangement has {len(idx)} modules, more than n_max = {ms.n_max}")
        for k in range(len(idx)):
            problem = _refused(ms, idx, k)
            if problem:
                raise ValueError(problem)

    # -- construction ----------------------------------------------------------------------------------------------
    @classmethod
    def from_names(cls, module_set: ModuleSet, names: Iterable[str]) -> "Arrangement":
        return cls(module_set, tuple(module_set.index(n) for n in names))

    @classmethod
    def parse(cls, module_set: ModuleSet, text: str) -> "Arrangement":
        """Parse the compact form `base-up > X5-9 > link-0.50 > tool` (also accepts commas). Refused: an empty
        text, an empty name between separators (`>>`, or one at either end), a sequence that cannot be built
        (ValueError); a name not in the catalogue (KeyError)."""
        if not isinstance(text, str):
            raise ValueError(f"an arrangement is text like 'base-up > X5-9 > tool', got {type(text).__name__}")
        if not text.strip():
            raise ValueError("empty arrangement string")
        parts = [p.strip() for p in text.replace(",", ">").split(">")]
        empty = next((k for k, p in enumerate(parts) if not p), None)
        if empty is not None:
            raise ValueError(f"arrangement {text!r}: no module name at position {empty} (two separators in a row, "
                             "or one at an end)")
        return cls.from_names(module_set, parts)

    def append(self, index: int) -> "Arrangement":
        """This arrangement and one module more. Only the new connection needs checking (the rest is this valid
        arrangement's), and the child's mass and joint count are this one's plus the module's: the same left-to-right
        sums `mass` and `n_joints` take, so the same floats, for the search's many children at a fraction of the cost."""
        i, ms = int(index), self.module_set
        idx = self.indices + (i,)
        if len(idx) > ms.n_max or _refused(ms, idx, len(idx) - 1):
            return Arrangement(ms, idx)  # refused, with the full check's message
        child = object.__new__(Arrangement)
        object.__setattr__(child, "module_set", ms)
        object.__setattr__(child, "indices", idx)
        child.__dict__["mass"] = float(self.mass + ms.masses[i]) if self.indices else float(ms.masses[i])
        child.__dict__["n_joints"] = self.n_joints + int(ms.is_actuator[i])
        return child

    def children(self) -> list["Arrangement"]:
        return [self.append(i) for i in np.flatnonzero(self.valid_next())]

    # -- properties ------------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.indices)

    def __eq__(self, other) -> bool:
        return isinstance(other, Arrangement) and self.indices == other.indices and \
            (self.module_set is other.module_set or self.module_set.key == other.module_set.key)

    def __hash__(self) -> int:
        return hash((self.module_set.name, self.indices))

    def __str__(self) -> str:
        return SEPARATOR.join(self.names)

    def __repr__(self) -> str:
        return f"Arrangement({self.module_set.name!r}, {str(self)!r})"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.module_set.names[i] for i in self.indices)

    @property
    def modules(self):
        return tuple(self.module_set.modules[i] for i in self.indices)

    @property
    def complete(self) -> bool:
        return bool(self.indices) and bool(self.module_set.is_end_effector[self.indices[-1]])

    @cached_property
    def n_joints(self) -> int:
        return int(self.module_set.is_actuator[list(self.indices)].sum()) if self.indices else 0

    @cached_property
    def mass(self) -> float:
        return float(sum(self.module_set.masses[i] for i in self.indices))

    def cost(self, w_joints: float, w_mass: float) -> float:
        """Penalty of eq. (5): w_J N_J(A) + w_M M(A)."""
        return w_joints * self.n_joints + w_mass * self.mass

    def valid_next(self) -> np.ndarray:
        """Boolean mask over the catalogue: modules that may be appended (`moduleset.next_mask`)."""
        ms = self.module_set
        if self.complete:
            return np.zeros(len(ms), dtype=bool)
        last = self.indices[-1] if self.indices else 0
        return next_mask(ms.follows[None], ms.is_base[None], ms.is_end_effector[None], ms.n_max, [last],
                         [len(self)])[0]

    @cached_property
    def one_hot(self) -> np.ndarray:
        """`n_max` x N_m one-hot rows, zero padded (section 3.1)."""
        ms = self.module_set
        x = np.zeros((ms.n_max, len(ms)), dtype=np.float32)
        x[np.arange(len(self)), list(self.indices)] = 1.0
        x.setflags(write=False)
        return x


def _refused(ms: ModuleSet, idx: tuple[int, ...], k: int) -> str | None:
    """What is wrong with module k of `idx`, its modules before k being right (None: nothing): the rule of which
    module may stand where, for building a sequence whole and for growing one."""
    i = idx[k]
    if not 0 <= i < len(ms):
        return f"module index {i} at position {k} is outside set {ms.name} (0..{len(ms) - 1})"
    if k == 0:
        return None if ms.is_base[i] else f"an arrangement starts with a base, not {ms.names[i]}"
    a = idx[k - 1]
    if not ms.follows[a, i]:
        allowed = ", ".join(ms.successors(a)) or "nothing"
        return f"{ms.names[i]} cannot follow {ms.names[a]} (position {k}); {ms.names[a]} accepts: {allowed}"
    if ms.is_end_effector[a]:
        return f"nothing can follow the end-effector {ms.names[a]} (position {k - 1})"
    return None


def random_arrangement(module_set: ModuleSet, rng: np.random.Generator, n_joints: int | None = None) -> Arrangement:
    """A uniformly random complete arrangement; with `n_joints`, one with exactly that many actuators."""
    ms = module_set
    follows, is_base, is_ee = ms.follows[None], ms.is_base[None], ms.is_end_effector[None]
    for _ in range(10000):
        seq: list[int] = []
        joints = 0
        while not (seq and ms.is_end_effector[seq[-1]]):
            mask = next_mask(follows, is_base, is_ee, ms.n_max, [seq[-1] if seq else 0], [len(seq)])[0]
            if n_joints is not None:
                mask &= ~ms.is_actuator if joints >= n_joints else ~ms.is_end_effector
            if not mask.any():
                break
            seq.append(int(rng.choice(np.flatnonzero(mask))))
            joints += int(ms.is_actuator[seq[-1]])
        if seq and ms.is_end_effector[seq[-1]] and (n_joints is None or joints == n_joints):
            return Arrangement(ms, tuple(seq))
    raise ValueError(f"set {ms.name} has no complete arrangement with {n_joints} joints within n_max = {ms.n_max}")
