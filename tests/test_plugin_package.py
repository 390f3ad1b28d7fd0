"""The third-party plugin package in examples/plugin_package (modsyn-printed-kit): pip installs it, modsyn finds its
module set, evaluator and heuristic through their entry points with no change to modsyn, and a search uses all three.

The package is installed with `pip install --target` into a temporary directory that only the subprocesses of this
test see (PYTHONPATH): the shared environment, where other modsyn processes may be running, never changes, and the
finaliser removes the directory, which is the uninstall."""
from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from modsyn import Arrangement, ModuleSet, Robot, Target, Task
from modsyn.evaluation import Evaluation, TargetResult

PACKAGE = Path(__file__).resolve().parents[1] / "examples" / "plugin_package"
SOURCE = PACKAGE / "src" / "modsyn_printed_kit"
KNOWN_ARM = "printed-mount > servo-mg996 > tube-0.10-twist > servo-mg996 > tube-0.20 > servo-mg996 > pen-holder"
BOX = [[-0.5, -0.5, -0.05], [0.5, 0.5, 0.6]]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(environment for subprocesses that see the installed package, install directory)."""
    work = tmp_path_factory.mktemp("plugin")
    src = work / "src"
    # built from a copy, so that setuptools' build/ and egg-info never land in the repository
    shutil.copytree(PACKAGE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    target = work / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                        "--no-warn-script-location", "--target", str(target), str(src)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(target)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    yield env, target
    shutil.rmtree(work, ignore_errors=True)


def modsyn(env, *args, timeout=180):
    return subprocess.run([sys.executable, "-m", "modsyn.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def kit() -> ModuleSet:
    return ModuleSet.load(SOURCE / "printed-kit.json")


def load_plugin_module(name):
    """A plugin module of the package, straight from its source file: this process's registry stays as it is."""
    spec = importlib.util.spec_from_file_location(f"_printed_kit_{name}", SOURCE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_modsyn_plugins_lists_the_package_parts(installed):
    env, _ = installed
    r = modsyn(env, "plugins")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    for group, name in (("module set", "printed-kit"), ("evaluator", "workspace-box"), ("heuristic", "reach")):
        hits = [ln for ln in lines if ln.startswith(group) and ln[len(group):].split()[0] == name]
        assert len(hits) == 1, r.stdout
        assert "[modsyn-printed-kit 0.1.0]" in hits[0]
    # the first-party plugins are all still there
    assert any(ln.startswith("evaluator") and "casadi-ik" in ln and "[modsyn " in ln for ln in lines)


def test_search_with_the_package_set_evaluator_and_heuristic(installed, tmp_path):
    env, _ = installed
    ms = kit()
    known = Robot(Arrangement.parse(ms, KNOWN_ARM))
    targets = []
    for q in ([0.3, 0.6, -1.0], [-0.8, -0.3, 1.2]):
        T = known.fk(q)
        targets.append({"position": T[:3, 3].tolist(), "axis": T[:3, 2].tolist()})
    task = tmp_path / "kit-task.json"
    task.write_text(json.dumps({"name": "kit-two", "targets": targets}))
    out = tmp_path / "out"
    r = modsyn(env, "search", task, "--set", "printed-kit", "--searcher", "best-first", "--heuristic", "reach",
               "--evaluator", "casadi-ik", "--evaluator", "workspace-box", "--option", f"workspace={json.dumps(BOX)}",
               "--max-evaluations", 80, "--no-pictures", "--out", out)
    assert r.returncode == 0, r.stderr
    d = json.loads((out / "result.json").read_text())
    assert d["module_set"] == "printed-kit"
    assert d["evaluators"] == ["casadi-ik", "workspace-box"]
    assert d["plugins"]["heuristic"] == {"name": "reach", "package": "modsyn-printed-kit", "version": "0.1.0"}
    assert d["plugins"]["evaluators"][1] == {"name": "workspace-box", "package": "modsyn-printed-kit",
                                             "version": "0.1.0"}
    assert 1 <= d["evaluations"] <= 80
    assert d["feasible"], r.stderr  # the 3-joint arm the targets come from is within the budget
    # every joint origin and the tip of every reached solution inside the box, recomputed here
    robot = Robot(Arrangement.from_names(ms, d["arrangement"]))
    lo, hi = np.array(BOX)
    data = robot.model.createData()
    for t in d["targets"]:
        assert t["reached"]
        q = np.array(t["joint_angles"])
        pin.framesForwardKinematics(robot.model, data, q)
        pts = [data.oMi[j].translation for j in range(1, robot.model.njoints)] + [data.oMf[robot.tip_frame].translation]
        assert all(np.all(p >= lo - 1e-9) and np.all(p <= hi + 1e-9) for p in pts)


def test_workspace_box_judges_the_previous_solutions():
    WorkspaceBox = load_plugin_module("workspace").WorkspaceBox
    ms = kit()
    robot = Robot(Arrangement.parse(ms, KNOWN_ARM))
    q = np.array([0.3, 0.6, -1.0])
    T = robot.fk(q)
    task = Task((Target(T[:3, 3], T[:3, 2]),))
    previous = Evaluation(robot.arrangement, [TargetResult(True, q, 0.0, 0.0)], task.cost(robot.arrangement),
                          ("casadi-ik",))
    roomy = WorkspaceBox(workspace=BOX).evaluate(robot, task, previous)
    assert roomy.targets[0].reached and roomy.evaluators == ("casadi-ik", "workspace-box")
    # a fence just below the tip: the tip is out, the joints are in
    low = [[-0.5, -0.5, -0.05], [0.5, 0.5, float(T[2, 3]) - 0.01]]
    fenced = WorkspaceBox(workspace=low).evaluate(robot, task, previous)
    assert not fenced.targets[0].reached and fenced.targets[0].failure == "workspace"
    assert not WorkspaceBox(workspace=low, workspace_points="tip").evaluate(robot, task, previous).targets[0].reached
    assert WorkspaceBox(workspace=[[-1, -1, -1], [1, 1, 1]], workspace_points="tip") \
        .evaluate(robot, task, previous).targets[0].reached
    with pytest.raises(ValueError, match="IK evaluator"):
        WorkspaceBox().evaluate(robot, task, None)
    with pytest.raises(ValueError, match="min <= max"):
        WorkspaceBox(workspace=[[1, 0, 0], [0, 1, 1]])


def test_reach_heuristic_rewards_targets_within_reach():
    ReachHeuristic = load_plugin_module("reach").ReachHeuristic
    ms = kit()
    h = ReachHeuristic(weight=2.0)
    parent = Arrangement.parse(ms, "printed-mount > servo-mg996 > tube-0.10")
    children = [parent.append(ms.index("servo-mg996")), parent.append(ms.index("pen-holder"))]
    near = Task((Target([0.1, 0.0, 0.05], [0, 0, 1]),))
    far = Task((Target([3.0, 0.0, 0.0], [0, 0, 1]),))
    h.prepare(ms, near)
    costs = np.array([near.cost(c) for c in children])
    assert h.score(parent, children, near) == pytest.approx(-costs + 2.0)
    assert h.score(parent, children, far) == pytest.approx(-costs)


# -- plugin interfaces and options ------------------------------------------------------------------------------------
def test_plugin_classes_are_checked_against_their_protocol_at_load():
    import warnings

    from modsyn.hookspecs import hookimpl
    from modsyn.registry import PluginError, PluginWarning, Registry, make_plugin_manager

    class NoEvaluate:  # an evaluator without evaluate()
        name, description, options = "lazy", "does nothing", {}

    class BadOptions:
        name, description, options = "bad-options", "options not a table", ["a", "b"]

        def score(self, parent, children, task):
            return np.zeros(len(children))

    class Fine:
        name, description, options = "fine", "uniform", {"w": (1.0, "old-style option")}

        def __init__(self, registry=None, w=1.0):
            self.w = w

        def score(self, parent, children, task):
            return np.zeros(len(children))

    class Package:
        @hookimpl
        def modsyn_evaluators(self):
            return [NoEvaluate]

        @hookimpl
        def modsyn_heuristics(self):
            return [BadOptions, Fine]

    reg = Registry(make_plugin_manager([Package()]))
    with pytest.warns(PluginWarning, match="bad-options"):
        with pytest.raises(PluginError, match=r"evaluator lazy \(package \(not installed\) Package\) does not "
                                              r"implement the Evaluator interface.*missing evaluate\(\)"):
            reg.get_class("evaluators", "lazy")
    with pytest.raises(PluginError, match=r"heuristic bad-options .*missing a valid option table"):
        reg.get_class("heuristics", "bad-options")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reg = Registry(make_plugin_manager([Package()]))
        assert reg.evaluator("casadi-ik").name == "casadi-ik"  # the others go on, after one warning each
        assert reg.heuristic("fine", w=2.5).w == 2.5   # the old table form: passed through untyped
    assert sorted(str(w.message).split()[1] for w in caught if w.category is PluginWarning) == ["bad-options", "lazy"]


def test_options_are_typed_checked_and_filled_by_their_table(reg):
    from modsyn.interfaces import OptionError, UnknownOption, options_of
    from modsyn_plugins.exhaustive import Exhaustive
    from modsyn_plugins.genetic import Genetic
    from modsyn_plugins.torque import Torque

    assert Torque().margin == 1.0 and Genetic().population == 30  # defaults come from the table, once
    for bad, word in (({"population": 1}, "population"), ({"population": 8.0}, "population"),
                      ({"elite": 1.0}, "elite"), ({"crossover": "two-point"}, "crossover"),
                      ({"mutation_rate": float("nan")}, "mutation_rate")):
        with pytest.raises(OptionError, match=f"genetic: option {word}"):
            Genetic(**bad)
    with pytest.raises(OptionError, match="stop_at_first: expected true or false"):
        Exhaustive(stop_at_first=1)
    with pytest.raises(UnknownOption, match="unknown option.*colour"):
        reg.searcher("genetic", colour="red")
    assert isinstance(UnknownOption("x"), LookupError)
    # command-line text, by each option's type: ints stay ints, booleans are true/false, None where allowed
    text = reg.options("searchers", "genetic", {"population": "8", "elite": "0.5", "generations": "null"}, text=True)
    assert text["population"] == 8 and type(text["population"]) is int and text["elite"] == 0.5
    assert text["generations"] is None and text["patience"] == 100
    assert reg.options("searchers", "exhaustive", {"stop_at_first": "false"}, text=True)["stop_at_first"] is False
    for bad in ("maybe", "yes", "1"):
        with pytest.raises(OptionError):
            reg.options("searchers", "exhaustive", {"stop_at_first": bad}, text=True)
    for bad in ("nan", "Infinity", "1e999", "-0.1", "0"):
        with pytest.raises(OptionError, match="option margin"):
            reg.options("evaluators", "torque", {"margin": bad}, text=True)
    assert reg.options("evaluators", "ompl-motion", {"planner": "RRTstar"}, text=True)["planner"] == "RRTstar"
    # the first-party plugins declare typed options (the dqn heuristic and the best-first family follow)
    for group, name in (("evaluators", "casadi-ik"), ("evaluators", "torque"), ("evaluators", "ompl-motion"),
                        ("searchers", "genetic"), ("searchers", "exhaustive"), ("heuristics", "ha-nlp")):
        assert all(o.type is not None for o in options_of(reg.get_class(group, name)).values()), name


def test_the_example_package_uses_both_option_forms():
    WorkspaceBox = load_plugin_module("workspace").WorkspaceBox
    ReachHeuristic = load_plugin_module("reach").ReachHeuristic
    from modsyn.interfaces import OptionError, resolve_options
    assert WorkspaceBox().points == "joints"
    with pytest.raises(OptionError, match="workspace_points: must be one of joints, tip"):
        WorkspaceBox(workspace_points="elbow")
    assert resolve_options(ReachHeuristic, {"weight": "2"}, text=True) == {"weight": 2}
    assert resolve_options(ReachHeuristic, {}) == {}  # the old form: the plugin's own defaults apply
