"""The plugin manager: loads every plugin registered under the entry-point group `modsyn` and looks parts up by name.

The core knows no plugin by name; it only asks the hooks of `modsyn.hookspecs`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pluggy

from . import hookspecs
from .files import load_data_file
from .moduleset import ModuleSet

GROUPS = {"module_sets": "module set", "evaluators": "evaluator", "heuristics": "heuristic", "searchers": "searcher"}


class PluginError(LookupError):
    pass


@dataclass(frozen=True)
class PluginInfo:
    group: str
    name: str
    description: str
    package: str
    version: str
    options: dict


class Registry:
    def __init__(self, pm: pluggy.PluginManager):
        self.pm = pm
        self._sets: dict[str, ModuleSet] | None = None
        self._set_sources: dict[str, tuple] = {}
        self._classes: dict[str, dict[str, type]] = {}
        self._origin: dict[int, tuple[str, str]] = {}
        for plugin, dist in pm.list_plugin_distinfo():
            self._origin[id(plugin)] = (dist.project_name, dist.version)
        for group in ("evaluators", "heuristics", "searchers"):
            found: dict[str, type] = {}
            for impl in getattr(pm.hook, f"modsyn_{group}").get_hookimpls():
                for cls in impl.function() or ():
                    found[cls.name] = cls
                    self._origin.setdefault(id(cls), self._origin.get(id(impl.plugin), ("?", "?")))
            self._classes[group] = found

    # -- module sets -----------------------------------------------------------------------------------------------
    def _load_sets(self) -> dict[str, ModuleSet]:
        if self._sets is not None:
            return self._sets
        pending: dict[str, tuple[dict, tuple]] = {}
        sets: dict[str, ModuleSet] = {}
        for impl in self.pm.hook.modsyn_module_sets.get_hookimpls():
            origin = self._origin.get(id(impl.plugin), ("?", "?"))
            for item in impl.function() or ():
                if isinstance(item, ModuleSet):
                    sets[item.name] = item
                    self._set_sources[item.name] = origin + ("python",)
                else:
                    data = load_data_file(Path(item))
                    pending[data.get("name", Path(item).stem)] = (data, origin + (str(item),))

        def resolve(name, stack=()):
            if name in sets:
                return sets[name]
            if name not in pending:
                raise PluginError(f"module set {name!r} is not installed")
            if name in stack:
                raise PluginError(f"module sets extend each other in a cycle: {' -> '.join(stack + (name,))}")
            data, origin = pending[name]
            sets[name] = ModuleSet.from_dict(data, resolve=lambda n: resolve(n, stack + (name,)))
            self._set_sources[name] = origin
            return sets[name]

        for name in list(pending):
            resolve(name)
        self._sets = dict(sorted(sets.items()))
        return self._sets

    def module_set_names(self) -> list[str]:
        return list(self._load_sets())

    def module_set(self, name: str) -> ModuleSet:
        sets = self._load_sets()
        if name not in sets:
            raise PluginError(f"unknown module set {name!r}; installed: {', '.join(sets) or 'none'}")
        return sets[name]

    # -- evaluators, heuristics, searchers -------------------------------------------------------------------------
    def names(self, group: str) -> list[str]:
        return sorted(self._classes[group])

    def get_class(self, group: str, name: str) -> type:
        found = self._classes[group]
        if name not in found:
            raise PluginError(f"unknown {GROUPS[group]} {name!r}; installed: {', '.join(sorted(found)) or 'none'}")
        return found[name]

    def create(self, group: str, name: str, **options):
        cls = self.get_class(group, name)
        allowed = getattr(cls, "options", {})
        unknown = set(options) - set(allowed)
        if unknown:
            raise PluginError(f"{GROUPS[group]} {name}: unknown option(s) {', '.join(sorted(unknown))}; "
                              f"options: {', '.join(allowed) or 'none'}")
        return cls(registry=self, **options)

    def evaluator(self, name: str, **options):
        return self.create("evaluators", name, **options)

    def heuristic(self, name: str, **options):
        return self.create("heuristics", name, **options)

    def searcher(self, name: str, **options):
        return self.create("searchers", name, **options)

    def version_of(self, obj) -> tuple[str, str]:
        return self._origin.get(id(type(obj)), self._origin.get(id(obj), ("?", "?")))

    def plugins(self) -> list[PluginInfo]:
        out = []
        for name, ms in self._load_sets().items():
            pkg, ver, _ = self._set_sources.get(name, ("?", "?", ""))
            out.append(PluginInfo("module set", name, ms.description, pkg, ver, {}))
        for group, classes in self._classes.items():
            for name, cls in sorted(classes.items()):
                pkg, ver = self._origin.get(id(cls), ("?", "?"))
                out.append(PluginInfo(GROUPS[group], name, getattr(cls, "description", ""), pkg, ver,
                                      dict(getattr(cls, "options", {}))))
        return out


def make_plugin_manager(extra_plugins=()) -> pluggy.PluginManager:
    pm = pluggy.PluginManager("modsyn")
    pm.add_hookspecs(hookspecs)
    pm.load_setuptools_entrypoints("modsyn")
    for p in extra_plugins:
        pm.register(p)
    return pm


@lru_cache(maxsize=1)
def registry() -> Registry:
    """The process-wide registry of installed plugins."""
    return Registry(make_plugin_manager())
