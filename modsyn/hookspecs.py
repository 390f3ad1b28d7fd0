"""The four plugin groups. A plugin is a plain module with `@hookimpl` functions, registered under the entry-point
group `modsyn`; first-party plugins are registered exactly like third-party ones."""
from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("modsyn")
hookimpl = pluggy.HookimplMarker("modsyn")


@hookspec
def modsyn_module_sets():
    """Return catalogues: `ModuleSet` objects and/or paths of JSON/YAML catalogue files."""


@hookspec
def modsyn_evaluators():
    """Return evaluator classes (see `modsyn.evaluation.Evaluator`)."""


@hookspec
def modsyn_heuristics():
    """Return heuristic classes (see `modsyn.search.Heuristic`)."""


@hookspec
def modsyn_searchers():
    """Return searcher classes (see `modsyn.search.Searcher`)."""
