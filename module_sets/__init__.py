"""The built-in catalogues: every JSON/YAML file in this folder is one module set."""
from __future__ import annotations

from pathlib import Path

from modsyn.hookspecs import hookimpl

FOLDER = Path(__file__).parent


@hookimpl
def modsyn_module_sets():
    return sorted(p for p in FOLDER.iterdir() if p.suffix in (".json", ".yaml", ".yml"))
