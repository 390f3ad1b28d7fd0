"""The four plugin groups. A plugin is a plain module with `@hookimpl` functions, registered under the entry-point
group `modsyn`; first-party plugins are registered exactly like third-party ones. The classes a hook returns follow
the protocols of `modsyn.interfaces` (checked when the registry loads them)."""
from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("modsyn")
hookimpl = pluggy.HookimplMarker("modsyn")


@hookspec
def modsyn_module_sets():
    """Return catalogues: `ModuleSet` objects and/or paths of JSON/YAML catalogue files
    (`modsyn.interfaces.ModuleSetProvider`)."""


@hookspec
def modsyn_evaluators():
    """Return evaluator classes (`modsyn.interfaces.Evaluator`; optional parts `Prepares`, `BatchEvaluator`,
    `TorqueLimited`)."""


@hookspec
def modsyn_heuristics():
    """Return heuristic classes (`modsyn.interfaces.Heuristic`; optional parts `Prepares`, `CatalogueSpecific`,
    `Trainable`)."""


@hookspec
def modsyn_searchers():
    """Return searcher classes (`modsyn.interfaces.Searcher`)."""
