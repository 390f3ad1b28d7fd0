"""The house rules of the code, read from the source with `ast` (nothing is imported): the core (`modsyn/`) imports
no CLI, no plugin and no catalogue package; no plugin imports another plugin; the scripts in bench/ use modsyn's
public API only. Imports inside functions count as much as those at the top, and so do `importlib.import_module`
and `__import__` with a literal name.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
# source folder -> import name (pyproject.toml's package-dir)
PACKAGES = {"modsyn": "modsyn", "plugins": "modsyn_plugins", "module_sets": "modsyn_module_sets"}
CORE_FORBIDDEN = ("modsyn.cli", "modsyn_plugins", "modsyn_module_sets")


def module_name(path: Path) -> str:
    """The import name of a source file under ROOT, e.g. plugins/dqn/env.py -> modsyn_plugins.dqn.env."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = [PACKAGES.get(rel.parts[0], rel.parts[0]), *rel.parts[1:]]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(source: str, name: str, is_package: bool) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in `source`, the module `name`; `from X import a` gives both X
    and X.a (a may be a submodule), relative imports resolved against the module's package."""
    package = name if is_package else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)] if node.level - 1 <= len(base) else []
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((node.lineno, module))
            out += [(node.lineno, f"{module}.{a.name}") for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) and \
                isinstance(node.args[0].value, str):
            f = node.func
            called = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if called in ("import_module", "__import__"):
                out.append((node.lineno, node.args[0].value))
    return out


def under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def core_violations(path: Path, source: str | None = None) -> list[str]:
    name = module_name(path)
    found = imported(path.read_text() if source is None else source, name, path.name == "__init__.py")
    bad = [(line, m) for line, m in found
           if any(under(m, p) for p in CORE_FORBIDDEN) or m.startswith("modsyn.cli_")]
    return [f"{path.relative_to(ROOT)}:{line} imports {m}" for line, m in bad]


def plugin_of(name: str) -> str:
    """The plugin a module belongs to: modsyn_plugins.X for plugins/X.py and for everything in plugins/X/."""
    return ".".join(name.split(".")[:2])


def plugin_violations(path: Path, source: str | None = None) -> list[str]:
    name = module_name(path)
    own = plugin_of(name)
    found = imported(path.read_text() if source is None else source, name, path.name == "__init__.py")
    bad = [(line, m) for line, m in found
           if m.startswith("modsyn_plugins.") and not under(m, own) and m != "modsyn_plugins"]
    return [f"{path.relative_to(ROOT)}:{line} imports {m} (another plugin)" for line, m in bad]


def sources(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def test_the_core_imports_neither_the_cli_nor_plugins_nor_catalogue_packages():
    core = [p for p in sources("modsyn") if not (p.parent == ROOT / "modsyn" and p.name.startswith("cli"))]
    assert len(core) > 20  # the walk found the core
    assert [v for p in core for v in core_violations(p)] == []


def test_no_plugin_imports_another_plugin():
    plugins = sources("plugins")
    assert any(p.parent.name == "dqn" for p in plugins)  # packages are walked into
    assert [v for p in plugins for v in plugin_violations(p)] == []


def test_bench_scripts_use_the_public_api_only():
    """bench/*.py are users of modsyn: no CLI internals, plugins or catalogue packages, no private names."""
    scripts = sources("bench")
    assert scripts
    problems = []
    for path in scripts:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("modsyn"):
                module, names = node.module, [a.name for a in node.names]
            elif isinstance(node, ast.Import):
                module, names = "", [a.name for a in node.names]
            else:
                continue
            for m in ([module] if module else []) + [f"{module}.{n}" if module else n for n in names]:
                if any(under(m, p) for p in CORE_FORBIDDEN):
                    problems.append(f"{path.name}:{node.lineno} imports {m}")
            problems += [f"{path.name}:{node.lineno} imports private {module}.{n}" for n in names
                         if module and n.startswith("_") and not n.endswith("__")]
    assert problems == []


# -- the checks catch what they are for: each kind of import, written where it is forbidden --------------------------
@pytest.mark.parametrize("where, source, expected", [
    ("modsyn/bench/run.py", "def f():\n    from ..cli import main\n", "modsyn.cli"),
    ("modsyn/bench/run.py", "from .. import cli\n", "modsyn.cli"),
    ("modsyn/search.py", "from .cli_catalogues import x\n", "modsyn.cli_catalogues"),
    ("modsyn/search.py", "import modsyn_plugins.genetic as g\n", "modsyn_plugins.genetic"),
    ("modsyn/hebi.py", "def f():\n    import modsyn_module_sets\n", "modsyn_module_sets"),
    ("modsyn/__init__.py", "from .cli import main\n", "modsyn.cli"),
    ("modsyn/task.py", "import importlib\nm = importlib.import_module('modsyn_plugins.torque')\n",
     "modsyn_plugins.torque"),
])
def test_core_check_finds_forbidden_imports(where, source, expected):
    found = core_violations(ROOT / where, source)
    assert len(found) >= 1 and any(f.endswith(f"imports {expected}") for f in found), found


@pytest.mark.parametrize("where, source, expected", [
    ("plugins/dqn/env.py", "from modsyn_plugins.best_first import BestFirst\n", "modsyn_plugins.best_first"),
    ("plugins/dqn/env.py", "def f():\n    from ..genetic import Genetic\n", "modsyn_plugins.genetic"),
    ("plugins/genetic.py", "from . import torque\n", "modsyn_plugins.torque"),
    ("plugins/genetic.py", "from modsyn_plugins import dqn\n", "modsyn_plugins.dqn"),
    ("plugins/dqn/__init__.py", "from .. import casadi_ik\n", "modsyn_plugins.casadi_ik"),
])
def test_plugin_check_finds_imports_of_other_plugins(where, source, expected):
    found = plugin_violations(ROOT / where, source)
    assert any(f.endswith(f"imports {expected} (another plugin)") for f in found), found


@pytest.mark.parametrize("where, source", [
    ("plugins/dqn/env.py", "from .features import FEATURES\nfrom . import network\n"),
    ("plugins/dqn/train.py", "def f():\n    from modsyn_plugins.dqn.heuristic import DQNHeuristic\n"),
    ("plugins/genetic.py", "from modsyn.chain import Chain\nimport numpy\n"),
])
def test_a_plugin_package_may_import_itself_and_the_core(where, source):
    assert plugin_violations(ROOT / where, source) == []
