"""Catalogues: an ordered set of modules (the index is the DQN action) and the connection rule between them."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Iterable

import numpy as np

from .files import load_data_file, save_data_file
from .module import Module

N_MAX = 16


def hardware_checks(modules: Iterable[Module]) -> tuple[str, ...]:
    """The checks an imported kit's hardware needs: torque limits where any actuator declares a finite peak torque
    (the importers' rule; a hand-written catalogue states its `checks` itself)."""
    return ("torque",) if any(m.joint is not None and math.isfinite(m.joint.peak_torque) for m in modules) else ()


@dataclass(frozen=True)
class ModuleSet:
    """An immutable catalogue.

    `follows[i, j]` is True when module j may be attached to the output of module i; it is derived from the modules'
    connector types, so a catalogue never lists its connection rule by hand.

    >>> from modsyn import ModuleSet, Module, Joint
    >>> ModuleSet("mini", [Module("base", "base", (), "mount"),
    ...                    Module("joint", "actuator", ("mount",), "flange", joint=Joint(), mass=0.3),
    ...                    Module("tool", "end_effector", ("flange",), None)]).names
    ('base', 'joint', 'tool')
    """

    name: str
    modules: tuple[Module, ...]
    n_max: int = N_MAX
    description: str = ""
    version: str = "1"
    checks: tuple[str, ...] = ()

    def __init__(self, name: str, modules: Iterable[Module], n_max: int = N_MAX, description: str = "",
                 version: str = "1", checks: Iterable[str] = ()):
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "modules", tuple(modules))
        object.__setattr__(self, "n_max", int(n_max))
        object.__setattr__(self, "description", description)
        object.__setattr__(self, "version", str(version))
        object.__setattr__(self, "checks", tuple(checks))
        names = [m.name for m in self.modules]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"module set {name}: duplicate module name(s) {', '.join(dup)}")
        for kind in ("base", "end_effector"):
            if not any(m.kind == kind for m in self.modules):
                raise ValueError(f"module set {name}: needs at least one {kind}")
        if self.n_max < 3:
            raise ValueError(f"module set {name}: n_max must be at least 3, got {n_max}")

    def __hash__(self):
        return hash(self.key)

    @cached_property
    def key(self) -> tuple:
        """What makes two catalogues the same: name, modules in order, n_max."""
        return (self.name, self.names, self.n_max)

    # -- lookups ---------------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.modules)

    def __getitem__(self, key: int | str) -> Module:
        return self.modules[self.index(key)] if isinstance(key, str) else self.modules[key]

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modules)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"module {name!r} is not in set {self.name} (modules: {', '.join(self.names)})") from None

    @cached_property
    def follows(self) -> np.ndarray:
        f = np.array([[b.accepts(a) for b in self.modules] for a in self.modules], dtype=bool)
        f.setflags(write=False)
        return f

    @cached_property
    def is_base(self) -> np.ndarray:
        return self._kind_mask("base")

    @cached_property
    def is_end_effector(self) -> np.ndarray:
        return self._kind_mask("end_effector")

    @cached_property
    def is_actuator(self) -> np.ndarray:
        return self._kind_mask("actuator")

    @cached_property
    def masses(self) -> np.ndarray:
        m = np.array([mod.mass for mod in self.modules])
        m.setflags(write=False)
        return m

    def _kind_mask(self, kind: str) -> np.ndarray:
        m = np.array([mod.kind == kind for mod in self.modules])
        m.setflags(write=False)
        return m

    def successors(self, name_or_index: int | str) -> tuple[str, ...]:
        i = self.index(name_or_index) if isinstance(name_or_index, str) else name_or_index
        return tuple(self.names[j] for j in np.flatnonzero(self.follows[i]))

    def subset(self, names: Iterable[str], name: str | None = None, n_max: int | None = None) -> "ModuleSet":
        """A smaller catalogue (same modules, same rules), e.g. for brute-force checks or quick training."""
        keep = [self[n] for n in names]
        return ModuleSet(name or f"{self.name}-subset", keep, n_max or self.n_max, self.description, self.version,
                         self.checks)

    # -- data files ------------------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "version": self.version, "n_max": self.n_max,
                "checks": list(self.checks), "modules": [m.to_dict() for m in self.modules]}

    @classmethod
    def from_dict(cls, d: dict, resolve=None) -> "ModuleSet":
        """`resolve(name) -> ModuleSet` looks up the set named by an `extends` key."""
        known = {"name", "description", "version", "n_max", "checks", "modules", "extends"}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"module set {d.get('name', '?')}: unknown key(s) {', '.join(sorted(unknown))}")
        if "name" not in d:
            raise ValueError("module set: missing key 'name'")
        modules: list[Module] = []
        checks: tuple = ()
        if "extends" in d:
            if resolve is None:
                raise ValueError(f"module set {d['name']}: 'extends' needs a way to look up {d['extends']!r}")
            parent = resolve(d["extends"])
            modules.extend(parent.modules)
            checks = parent.checks
        modules.extend(Module.from_dict(m) for m in d.get("modules", []))
        return cls(d["name"], modules, d.get("n_max", N_MAX), d.get("description", ""), d.get("version", "1"),
                   d.get("checks", checks))

    @classmethod
    def load(cls, path: str | Path, resolve=None) -> "ModuleSet":
        path = Path(path)
        return cls.from_dict(load_data_file(path), resolve=resolve)

    def save(self, path: str | Path) -> None:
        save_data_file(self.to_dict(), Path(path))
