"""Catalogue files are read strictly (every refusal a CatalogueError naming file, module and field), declare the checks
their hardware needs, can never be accepted when no arrangement could complete; installed catalogue packages that
are broken or clash break only what uses them."""
from __future__ import annotations

import copy
import itertools
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from modsyn import Arrangement, Module, ModuleSet
from modsyn.evaluation import default_evaluators
from modsyn.hookspecs import hookimpl
from modsyn.moduleset import CatalogueError
from modsyn.registry import PluginError, PluginWarning, Registry, make_plugin_manager

from test_catalogue import MINI

FIXTURES = Path(__file__).parent / "fixtures"


def write(tmp_path, data, name="my-kit.json") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if name.endswith(".yaml") else json.dumps(data))
    return p


def edited(edit) -> dict:
    d = copy.deepcopy(MINI)
    edit(d)
    return d


def _set(path, value):
    def edit(d):
        *keys, last = path
        x = d
        for k in keys:
            x = x[k]
        x[last] = value
    return edit


def _drop(path):
    def edit(d):
        *keys, last = path
        x = d
        for k in keys:
            x = x[k]
        del x[last]
    return edit


# (edit of MINI, the field the error must name, a word of the problem)
BAD = [
    (_drop(("modules", 2, "mass")), "modules[2] (arm).mass", "required"),
    (_set(("modules", 2, "mass"), True), "modules[2] (arm).mass", "number"),
    (_set(("modules", 2, "mass"), "0.15"), "modules[2] (arm).mass", "number"),
    (_set(("modules", 2, "mass"), -0.1), "modules[2] (arm).mass", "within"),
    (_set(("modules", 2, "mass"), 1e308), "modules[2] (arm).mass", "within"),
    (_set(("modules", 1, "inputs"), "m"), "modules[1] (motor).inputs", "list"),
    (_drop(("modules", 1, "inputs")), "modules[1] (motor).inputs", "required"),
    (_set(("modules", 1, "inputs"), ["m", "typo"]), "modules[1] (motor).inputs[1]", "output of no module"),
    (lambda d: d["modules"].append({"name": "spare", "kind": "link", "inputs": ["f"], "output": "nowhere",
                                    "mass": 0.1}), "modules[4] (spare).output", "accepted by no module"),
    (_drop(("modules", 2, "output")), "modules[2] (arm).output", "required"),
    (_set(("modules", 3, "output"), "f"), "modules[3] (grip).output", "end-effector"),
    (_set(("modules", 0, "inputs"), ["f"]), "modules[0] (floor).inputs", "base"),
    (_set(("modules", 2, "transform", "xyz"), [1e200, 0, 0]), "modules[2] (arm).transform.xyz[0]", "within"),
    (_set(("modules", 2, "transform", "xyz"), [True, 0, 0]), "modules[2] (arm).transform.xyz[0]", "number"),
    (_set(("modules", 2, "transform", "xyz"), [0, 0]), "modules[2] (arm).transform.xyz", "3 numbers"),
    (_set(("modules", 2, "com"), ["0.1", 0, 0]), "modules[2] (arm).com[0]", "number"),
    (_drop(("modules", 1, "joint")), "modules[1] (motor).joint", "required"),
    (_set(("modules", 1, "joint", "lower"), 3.0), "modules[1] (motor).joint.upper", "lower"),
    (_set(("modules", 1, "joint", "peak_torque"), 0), "modules[1] (motor).joint.peak_torque", "> 0"),
    (_set(("modules", 1, "joint", "peak_torque"), 1e9), "modules[1] (motor).joint.peak_torque", "within"),
    (_set(("modules", 1, "joint", "stiffness"), 3), "modules[1] (motor).joint.stiffness", "unknown key"),
    (_set(("modules", 2, "joint"), {}), "modules[2] (arm).joint", "only an actuator"),
    (_set(("modules", 0, "colour"), "red"), "modules[0] (floor).colour", "unknown key"),
    (_set(("modules", 2, "kind"), "wheel"), "modules[2] (arm).kind", "expected one of"),
    (_set(("modules", 2, "shapes"), [{"type": "cone", "radius": 1}]), "modules[2] (arm).shapes[0].type", "cone"),
    (_set(("modules", 2, "shapes"), [{"type": "box", "size": [0.1, 0, 0.1]}]), "modules[2] (arm).shapes[0].size[1]",
     "> 0"),
    (_set(("modules", 2, "inertia"), [-1, 0, 0, 0, 0, 0]), "modules[2] (arm).inertia", ">= 0"),
    (_set(("n_max",), 1000), "n_max", "[3, 64]"),
    (_set(("n_max",), 2), "n_max", "[3, 64]"),
    (_set(("n_max",), 7.0), "n_max", "integer"),
    (_set(("n_max",), True), "n_max", "integer"),
    (_set(("checks",), "torque"), "checks", "list"),
    (_set(("modules",), "floor"), "modules", "list"),
    (_set(("version",), 1), "version", "string"),
    (_set(("name",), "my kit"), "name", "word"),
    (_set(("name",), "kits/mine"), "name", "word"),
]


@pytest.mark.parametrize("edit,field,word", BAD, ids=[f"{f}-{w}" for _, f, w in BAD])
def test_bad_catalogue_named_by_file_and_field(tmp_path, edit, field, word):
    p = write(tmp_path, edited(edit))
    with pytest.raises(CatalogueError) as info:
        ModuleSet.load(p)
    e = info.value
    assert e.field == field and word in e.problem, str(e)
    assert str(e) == f"{p}: {field}: {e.problem}"
    assert "\n" not in str(e)


def test_huge_integer_is_refused_by_field(tmp_path):
    p = write(tmp_path, edited(_set(("modules", 2, "mass"), 10 ** 400)))
    with pytest.raises(CatalogueError) as info:
        ModuleSet.load(p)
    assert str(info.value).startswith(f"{p}: modules[2]") and "mass" in str(info.value), str(info.value)
    assert "large" in str(info.value)


def test_yaml_booleans_and_strings_are_no_numbers(tmp_path):
    good = write(tmp_path, MINI, "mini.yaml")
    text = good.read_text()
    assert "mass: 0.15" in text
    for bad in ("mass: yes", "mass: '0.15'", "mass: .inf"):
        good.write_text(text.replace("mass: 0.15", bad))
        with pytest.raises(CatalogueError, match=r"mini\.yaml: modules\[2\] \(arm\)\.mass"):
            ModuleSet.load(good)


def test_torque_check_needs_declared_peak_torques(tmp_path):
    d = edited(_set(("checks",), ["torque"]))
    assert ModuleSet.load(write(tmp_path, d)).checks == ("torque",)
    del d["modules"][1]["joint"]["peak_torque"]
    with pytest.raises(CatalogueError, match=r"modules\[1\] \(motor\)\.joint\.peak_torque: required"):
        ModuleSet.load(write(tmp_path, d))
    # without the check an undeclared peak torque is no limit, and the data saved again stays JSON (no Infinity)
    d["checks"] = []
    ms = ModuleSet.load(write(tmp_path, d))
    assert ms["motor"].joint.peak_torque == float("inf")
    ms.save(tmp_path / "again.json")
    assert "Infinity" not in (tmp_path / "again.json").read_text()
    assert ModuleSet.load(tmp_path / "again.json").to_dict() == ms.to_dict()


def test_set_that_can_never_complete_is_refused(tmp_path):
    # the tool fits only after a link: floor > motor > arm > grip is the shortest robot, 4 modules
    d = edited(_set(("modules", 3, "inputs"), ["l"]))
    assert ModuleSet.load(write(tmp_path, dict(d, n_max=4))).shortest_complete() == 4
    with pytest.raises(CatalogueError, match=r"my-kit\.json: n_max: no arrangement can ever be complete.*4 modules"):
        ModuleSet.load(write(tmp_path, dict(d, n_max=3)))
    # every connector type is met, but no chain leads from the base to the tool
    cut = {"name": "cut", "modules": [
        {"name": "floor", "kind": "base", "output": "m", "mass": 0},
        {"name": "motor", "kind": "actuator", "inputs": ["m", "f"], "output": "f", "mass": 0.3, "joint": {}},
        {"name": "loop", "kind": "link", "inputs": ["g"], "output": "g", "mass": 0.1},
        {"name": "grip", "kind": "end_effector", "inputs": ["g"], "mass": 0.05}]}
    with pytest.raises(CatalogueError, match=r"cut\.json: modules: no arrangement can ever be complete"):
        ModuleSet.load(write(tmp_path, cut, "cut.json"))


def _shortest_by_enumeration(ms) -> int | None:
    """Grow every arrangement by the action mask, level by level: the first level holding a complete one."""
    level = [Arrangement(ms)]
    for length in range(1, ms.n_max + 1):
        level = [c for a in level for c in a.children()]
        if any(a.complete for a in level):
            return length
        level = list({a.indices: a for a in level}.values())[:5000]
    return None


def test_shortest_complete_matches_enumeration(rng):
    types = ["a", "b", "c"]
    checked = 0
    for trial in range(60):
        mods = [Module("base", "base", (), str(rng.choice(types)), mass=0.0)]
        for k in range(int(rng.integers(1, 5))):
            ins = tuple(sorted(set(rng.choice(types, size=int(rng.integers(1, 3))))))
            mods.append(Module(f"m{k}", "link", ins, str(rng.choice(types)), mass=0.1))
        mods.append(Module("tool", "end_effector", (str(rng.choice(types)),), None, mass=0.1))
        try:
            ms = ModuleSet("random", mods, n_max=6)
        except CatalogueError as e:
            assert "no arrangement can ever be complete" in str(e)
            big = ModuleSet.__new__(ModuleSet)  # the same modules, unchecked, to enumerate
            object.__setattr__(big, "name", "random")
            object.__setattr__(big, "modules", tuple(mods))
            object.__setattr__(big, "n_max", 6)
            object.__setattr__(big, "checks", ())
            assert _shortest_by_enumeration(big) is None
            continue
        assert ms.shortest_complete() == _shortest_by_enumeration(ms)
        checked += 1
    assert checked >= 10


# -- checks declared in the data --------------------------------------------------------------------------------------
def test_checks_are_data_not_names(reg, tmp_path):
    h11, h16 = reg.module_set("hebi-11"), reg.module_set("hebi-16-torque")
    assert h11.checks == () and h16.checks == ("torque",)
    assert reg.module_set("synthetic-30-torque").checks == ("torque",)
    assert default_evaluators(h11) == ["casadi-ik"] and default_evaluators(h16) == ["casadi-ik", "torque"]
    # the name says nothing: a set named *-torque without checks gets none, one that declares them gets them
    d = h11.to_dict()
    renamed = ModuleSet.from_dict(dict(d, name="mine-torque"))
    assert default_evaluators(renamed) == ["casadi-ik"]
    declared = ModuleSet.from_dict(dict(d, name="plain", checks=["torque"]))
    assert default_evaluators(declared) == ["casadi-ik", "torque"]
    # round trip, JSON and YAML; a child set inherits its parent's checks unless it states its own
    for suffix in (".json", ".yaml"):
        declared.save(tmp_path / f"plain{suffix}")
        assert ModuleSet.load(tmp_path / f"plain{suffix}").checks == ("torque",)
    child = {"name": "child", "extends": "hebi-16-torque", "modules": []}
    assert ModuleSet.from_dict(child, resolve=reg.module_set).checks == ("torque",)
    assert ModuleSet.from_dict(dict(child, checks=[]), resolve=reg.module_set).checks == ()


def test_importers_declare_torque_checks_for_peak_torques():
    from modsyn.hrdf import import_hrdf
    from modsyn.timor import import_timor
    assert import_hrdf([FIXTURES / "A-2085-06G.hrdf"], "h").module_set.checks == ("torque",)
    timor = import_timor(FIXTURES / "timor_modules.json", "t", skip_unsupported=True).module_set
    assert all(np.isfinite(m.joint.peak_torque) for m in timor.modules if m.joint) and timor.checks == ("torque",)


# -- installed catalogue packages ---------------------------------------------------------------------------------------
def _plugin(name, items):
    def modsyn_module_sets(self):
        if isinstance(items, Exception):
            raise items
        return items
    return type(name, (), {"modsyn_module_sets": hookimpl(modsyn_module_sets)})()


def test_broken_installed_catalogue_breaks_only_its_own_name(tmp_path, hebi11):
    bad = write(tmp_path, edited(_drop(("modules", 2, "mass"))), "broken-kit.json")
    reg = Registry(make_plugin_manager([_plugin("BrokenKit", [bad]), _plugin("Crashing", RuntimeError("boom"))]))
    with pytest.warns(PluginWarning) as caught:
        ms = reg.module_set("hebi-11")
    assert ms.to_dict() == hebi11.to_dict()
    text = [str(w.message) for w in caught]
    assert any(f"{bad}: modules[2] (arm).mass: required" in t and "BrokenKit" in t for t in text), text
    assert any("Crashing" in t and "boom" in t for t in text), text
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once only
        reg.module_set("hebi-16-torque")
        assert "mini" not in reg.module_set_names()
    with pytest.raises(CatalogueError, match=r"broken-kit\.json: modules\[2\] \(arm\)\.mass: required"):
        reg.module_set("mini")


def test_name_clashes_name_both_packages(hebi11):
    twin = ModuleSet.from_dict(dict(hebi11.to_dict(), description="another hebi-11"))
    extra = ModuleSet.from_dict(dict(MINI, name="kit"))
    reg = Registry(make_plugin_manager([_plugin("VendorA", [extra]), _plugin("VendorB", [extra, twin])]))
    with pytest.warns(PluginWarning):
        with pytest.raises(PluginError, match=r"'kit' is defined by two packages: .*VendorA.* and .*VendorB"):
            reg.module_set("kit")
    with pytest.raises(PluginError, match=r"'hebi-11' is defined by two packages: modsyn 0\.1\.0 .* and .*VendorB"):
        reg.module_set("hebi-11")
    assert reg.module_set("synthetic-30-torque").name == "synthetic-30-torque"  # the others go on


def test_catalogue_file_by_path(reg, tmp_path, hebi11):
    d = hebi11.to_dict()
    d["name"] = "my-kit"
    d["modules"] = [m for m in d["modules"] if m["name"] != "link-0.25"]
    (tmp_path / "kits").mkdir()
    for suffix in (".json", ".yaml"):
        p = write(tmp_path / "kits", d, f"my-kit{suffix}")
        ms = reg.module_set(str(p))
        assert ms.name == "my-kit" and len(ms) == 10 and reg.file_of(ms) == str(p.resolve())
        assert reg.module_set(f"kits/my-kit{suffix}", relative_to=tmp_path).to_dict() == ms.to_dict()
        assert reg.module_set(Path(f"my-kit{suffix}"), relative_to=tmp_path / "kits") is ms  # cached
    with pytest.raises(CatalogueError, match=r"nope\.yaml: cannot read"):
        reg.module_set("nope.yaml")
    # a file may not pass itself off as an installed set with other contents (its networks, its results)
    p = write(tmp_path, dict(d, name="hebi-11"), "fake.json")
    with pytest.raises(CatalogueError, match=r"fake\.json: name: 'hebi-11' is the name of an installed module set"):
        reg.module_set(str(p))
    assert reg.module_set(str(write(tmp_path, hebi11.to_dict(), "copy.json"))).to_dict() == hebi11.to_dict()
