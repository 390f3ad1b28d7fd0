"""Module set plugin: the `printed-kit` catalogue, a data file shipped inside this package."""
from __future__ import annotations

from pathlib import Path

from modsyn.hookspecs import hookimpl

KIT = Path(__file__).with_name("printed-kit.json")


@hookimpl
def modsyn_module_sets():
    # a path is enough: modsyn loads (and validates) the file the first time a set is asked for
    return [KIT]
