"""The plugin manager: loads every plugin registered under the entry-point group `modsyn` and looks parts up by name.

The core knows no plugin by name; it only asks the hooks of `modsyn.hookspecs`. Each part is checked when it is
loaded (a class against its protocol in `modsyn.interfaces`, a catalogue by `ModuleSet.from_dict`); a broken part or
package breaks only what uses it: asking for it raises its error, everything else goes on after one warning
(`PluginWarning`, which the command line prints as one `modsyn: warning:` line). Two packages offering the same name
is such an error, naming both.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pluggy

from . import hookspecs
from .files import load_data_file
from .interfaces import PROTOCOLS, missing_members, options_of, resolve_options
from .moduleset import CatalogueError, ModuleSet

GROUPS = {"module_sets": "module set", "evaluators": "evaluator", "heuristics": "heuristic", "searchers": "searcher"}
CATALOGUE_SUFFIXES = (".json", ".yaml", ".yml")


class PluginError(LookupError):
    pass


class PluginWarning(UserWarning):
    """A broken plugin or catalogue that the current command does not use."""


@dataclass(frozen=True)
class PluginInfo:
    group: str
    name: str
    description: str
    package: str
    version: str
    options: dict


def _who(origin: tuple) -> str:
    return " ".join(p for p in origin if p)


def is_catalogue_path(name_or_path) -> bool:
    """A set named by a file: a path value, or a string with a path separator or a catalogue file suffix."""
    if isinstance(name_or_path, os.PathLike):
        return True
    s = str(name_or_path)
    return any(sep and sep in s for sep in (os.sep, os.altsep, "/")) or s.lower().endswith(CATALOGUE_SUFFIXES)


class Registry:
    def __init__(self, pm: pluggy.PluginManager):
        self.pm = pm
        self._sets: dict[str, ModuleSet] | None = None
        self._set_sources: dict[str, tuple] = {}
        self._broken_sets: dict[str, Exception] = {}
        self._file_sets: dict[tuple, ModuleSet] = {}
        self._classes: dict[str, dict[str, type]] = {}
        self._broken: dict[str, dict[str, str]] = {}
        self._problems: list[str] = list(getattr(pm, "modsyn_load_problems", ()))
        self._warned: set[str] = set()
        self._origin: dict[int, tuple[str, str]] = dict(getattr(pm, "modsyn_origins", {}))
        for plugin, dist in pm.list_plugin_distinfo():
            self._origin[id(plugin)] = (dist.project_name, dist.version)
        for group in ("evaluators", "heuristics", "searchers"):
            self._load_classes(group)

    def _package(self, plugin) -> str:
        if id(plugin) in self._origin:
            return " ".join(self._origin[id(plugin)])
        # registered in code, not by an installed distribution: its module or class names it
        return f"(not installed) {getattr(plugin, '__name__', None) or type(plugin).__name__}"

    def _hook_items(self, group: str):
        """(hookimpl, items) of every plugin's hook of the group; a hook that raises is a broken package."""
        for impl in getattr(self.pm.hook, f"modsyn_{group}").get_hookimpls():
            try:
                items = list(impl.function() or ())
            except Exception as e:
                self._problems.append(f"package {self._package(impl.plugin)}: modsyn_{group}() failed: "
                                      f"{type(e).__name__}: {e}")
                continue
            yield impl, items

    def _load_classes(self, group: str) -> None:
        found: dict[str, type] = {}
        packages: dict[str, str] = {}
        broken: dict[str, str] = {}
        for impl, items in self._hook_items(group):
            for cls in items:
                if id(impl.plugin) in self._origin:
                    self._origin.setdefault(id(cls), self._origin[id(impl.plugin)])
                name = getattr(cls, "name", None)
                package = self._package(cls) if id(cls) in self._origin else self._package(impl.plugin)
                if not isinstance(name, str) or not name:
                    self._problems.append(f"package {package}: a {GROUPS[group]} without a name ({cls!r})")
                    continue
                if name in found and found[name] is not cls:
                    broken[name] = (f"{GROUPS[group]} {name!r} is defined by two packages: "
                                    f"{packages[name]} and {package}; uninstall one")
                    continue
                missing = missing_members(cls, PROTOCOLS[group])
                if missing:
                    broken[name] = (f"{GROUPS[group]} {name} (package {package}) does not implement the "
                                    f"{PROTOCOLS[group].__name__} interface of modsyn.interfaces: missing "
                                    f"{', '.join(missing)}")
                    continue
                found[name] = cls
                packages[name] = package
        for name in broken:
            found.pop(name, None)
        self._classes[group] = found
        self._broken[group] = broken

    def _warn(self, skip: str | None = None) -> None:
        """Warn once about every broken part, except the one being asked for (which raises instead)."""
        messages = list(self._problems)
        messages += [m for group in self._broken.values() for n, m in group.items() if n != skip]
        messages += [str(e) for n, e in self._broken_sets.items() if n != skip]
        for m in messages:
            if m not in self._warned:
                self._warned.add(m)
                warnings.warn(m, PluginWarning, stacklevel=3)

    # -- module sets -----------------------------------------------------------------------------------------------
    def _load_sets(self) -> dict[str, ModuleSet]:
        if self._sets is not None:
            return self._sets
        offers: dict[str, list[tuple]] = {}  # name -> [(data or ModuleSet, origin, source)]
        for impl, items in self._hook_items("module_sets"):
            origin = tuple(self._package(impl.plugin).rsplit(" ", 1)) if id(impl.plugin) in self._origin else \
                (self._package(impl.plugin), "")
            for item in items:
                if isinstance(item, ModuleSet):
                    offers.setdefault(item.name, []).append((item, origin, "python"))
                elif isinstance(item, (str, os.PathLike)):
                    path = Path(item)
                    try:
                        data = load_data_file(path)
                    except ValueError as e:
                        self._broken_sets[path.stem] = CatalogueError("", "", f"{e} (package {_who(origin)})")
                        continue
                    name = data.get("name") if isinstance(data.get("name"), str) else path.stem
                    offers.setdefault(name, []).append((data, origin, str(path)))
                else:
                    self._problems.append(f"package {_who(origin)}: modsyn_module_sets() returned {item!r}, "
                                          f"neither a ModuleSet nor a catalogue file path")
        pending: dict[str, tuple] = {}
        sets: dict[str, ModuleSet] = {}
        for name, found in offers.items():
            if len(found) > 1:
                who = " and ".join(f"{_who(o)} ({src})" for _, o, src in found)
                self._broken_sets[name] = PluginError(f"module set {name!r} is defined by two packages: {who}; "
                                                      f"uninstall or rename one")
            elif isinstance(found[0][0], ModuleSet):
                sets[name] = found[0][0]
                self._set_sources[name] = found[0][1] + ("python",)
            else:
                pending[name] = found[0]

        def resolve(name, stack=()):
            if name in sets:
                return sets[name]
            if name in self._broken_sets:
                raise self._broken_sets[name]
            if name not in pending:
                raise PluginError(f"module set {name!r} is not installed")
            if name in stack:
                raise PluginError(f"module sets extend each other in a cycle: {' -> '.join(stack + (name,))}")
            data, origin, source = pending[name]
            try:
                ms = ModuleSet.from_dict(data, resolve=lambda n: resolve(n, stack + (name,)), source=source,
                                         base_dir=Path(source).parent)  # a mesh file is relative to its catalogue
            except (CatalogueError, PluginError) as e:
                if not stack:  # a parent's failure is recorded under the parent's own name
                    self._broken_sets[name] = CatalogueError("", "", f"{e} (package {_who(origin)})")
                raise
            sets[name] = ms
            self._set_sources[name] = origin + (source,)
            return ms

        for name in pending:
            try:
                resolve(name)
            except (CatalogueError, PluginError) as e:
                self._broken_sets.setdefault(name, CatalogueError("", "", f"{e} (package {_who(pending[name][1])})"))
        self._sets = dict(sorted(sets.items()))
        return self._sets

    def module_set_names(self) -> list[str]:
        sets = self._load_sets()
        self._warn()
        return list(sets)

    def module_set(self, name_or_path, relative_to: Path | str | None = None) -> ModuleSet:
        """A catalogue by installed name, or from a JSON/YAML file where `name_or_path` is a path (a path value, or
        text with a path separator or a .json/.yaml/.yml suffix); a relative path is taken from `relative_to` (e.g.
        a task file's folder) or else the working directory. A file's `extends` names an installed set; its own name
        may not be that of an installed set with other contents."""
        if is_catalogue_path(name_or_path):
            return self._module_set_file(Path(name_or_path).expanduser(), relative_to)
        name = str(name_or_path)
        sets = self._load_sets()
        self._warn(skip=name)
        if name in self._broken_sets:
            raise self._broken_sets[name]
        if name not in sets:
            raise PluginError(f"unknown module set {name!r}; installed: {', '.join(sets) or 'none'} "
                              f"(or give a catalogue file: a path ending in .json or .yaml)")
        return sets[name]

    def _module_set_file(self, path: Path, relative_to) -> ModuleSet:
        if relative_to is not None and not path.is_absolute():
            path = Path(relative_to) / path
        try:
            stat = path.stat()
            key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
        except OSError:
            key = None
        if key in self._file_sets:
            return self._file_sets[key]
        ms = ModuleSet.load(path, resolve=self.module_set)
        installed = self._load_sets().get(ms.name)
        if installed is not None and installed.to_dict() != ms.to_dict():
            pkg = " ".join(self._set_sources.get(ms.name, ("?", "?"))[:2])
            raise CatalogueError(str(path), "name", f"{ms.name!r} is the name of an installed module set (package "
                                                    f"{pkg}) with other contents; give this catalogue its own name")
        if key is not None:
            self._file_sets[key] = ms
        return ms

    def file_of(self, module_set: ModuleSet) -> str | None:
        """The catalogue file a set was loaded from by `module_set(path)` (absolute), or None."""
        return next((key[0] for key, ms in self._file_sets.items() if ms is module_set), None)

    def module_set_source(self, name: str) -> tuple[str, str, str]:
        """(package, version, file or 'python') of an installed set."""
        self._load_sets()
        return self._set_sources.get(name, ("?", "?", ""))

    # -- evaluators, heuristics, searchers -------------------------------------------------------------------------
    def names(self, group: str) -> list[str]:
        self._warn()
        return sorted(self._classes[group])

    def get_class(self, group: str, name: str) -> type:
        self._warn(skip=name)
        if name in self._broken[group]:
            raise PluginError(self._broken[group][name])
        found = self._classes[group]
        if name not in found:
            raise PluginError(f"unknown {GROUPS[group]} {name!r}; installed: {', '.join(sorted(found)) or 'none'}")
        return found[name]

    def options(self, group: str, name: str, given: dict, text: bool = False) -> dict:
        """The validated keyword arguments of a plugin (defaults filled); `text`: string values come from the
        command line and are parsed by each option's type. Unknown options are refused by name."""
        return resolve_options(self.get_class(group, name), given, text, what=f"{GROUPS[group]} {name}")

    def declared(self, group: str, name: str, given: dict) -> dict:
        """The part of `given` (options for a whole stack) that this plugin declares: each evaluator of a stack takes
        its own from one set of `--option`s."""
        table = options_of(self.get_class(group, name))
        return {k: v for k, v in given.items() if k in table}

    def create(self, group: str, name: str, **options):
        cls = self.get_class(group, name)
        return cls(registry=self, **self.options(group, name, options))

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
                                      options_of(cls)))
        self._warn()
        return out


def make_plugin_manager(extra_plugins=()) -> pluggy.PluginManager:
    """A plugin manager with every installed `modsyn` entry point; one that fails to import is recorded (the
    registry warns about it) instead of stopping every command."""
    import importlib.metadata

    pm = pluggy.PluginManager("modsyn")
    pm.add_hookspecs(hookspecs)
    pm.modsyn_load_problems, pm.modsyn_origins = [], {}
    for dist in list(importlib.metadata.distributions()):
        for ep in dist.entry_points:
            if ep.group != "modsyn" or pm.has_plugin(ep.name) or pm.is_blocked(ep.name):
                continue
            package = f"{dist.metadata['name']} {dist.version}"
            try:
                plugin = ep.load()
                pm.register(plugin, name=ep.name)
            except Exception as e:
                pm.modsyn_load_problems.append(f"package {package}: plugin {ep.name} ({ep.value}) does not load: "
                                               f"{type(e).__name__}: {e}")
                continue
            pm.modsyn_origins[id(plugin)] = (dist.metadata["name"], dist.version)
    for p in extra_plugins:
        pm.register(p)
    return pm


@lru_cache(maxsize=1)
def registry() -> Registry:
    """The process-wide registry of installed plugins."""
    return Registry(make_plugin_manager())
