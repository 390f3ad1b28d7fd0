"""Catalogues, connection rules, arrangements, masses and cost (eq. 5), against DESIGN.md and the HEBI reference."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from modsyn import Arrangement, Joint, Module, ModuleSet, Origin, Robot
from modsyn.arrangement import random_arrangement
from modsyn.moduleset import CatalogueError
from modsyn.hookspecs import hookimpl
from modsyn.registry import Registry, make_plugin_manager

from conftest import MASS

HEBI11_NAMES = ["base-up", "base-side", "base-down", "X5-9", "link-0.25", "link-0.25-twist", "link-0.50",
                "link-0.50-twist", "bracket-light-right", "bracket-heavy-right-outside", "tool"]
HEBI16_EXTRA = ["X8-16", "link-0.125", "link-0.125-twist", "link-0.375", "link-0.375-twist"]

KIND = {"base-up": "base", "base-side": "base", "base-down": "base", "X5-9": "actuator", "X8-16": "actuator",
        "bracket-light-right": "bracket", "bracket-heavy-right-outside": "bracket", "tool": "end_effector",
        **{n: "link" for n in HEBI11_NAMES + HEBI16_EXTRA if n.startswith("link-")}}

# the reference's interface rules, by kind (and: nothing follows an end-effector, nothing is followed by a base)
RULE = {
    "base": {"actuator"},
    "actuator": {"link", "bracket", "end_effector"},
    "link": {"actuator", "end_effector"},
    "bracket": {"actuator", "end_effector"},
    "end_effector": set(),
}


def allowed(a: str, b: str) -> bool:
    return KIND[b] in RULE[KIND[a]]


# -- catalogue contents -----------------------------------------------------------------------------------------------
def test_builtin_names_in_catalogue_order(hebi11, hebi16):
    assert list(hebi11.names) == HEBI11_NAMES
    assert list(hebi16.names) == HEBI11_NAMES + HEBI16_EXTRA
    assert hebi11.n_max == 16 and hebi16.n_max == 16


@pytest.mark.parametrize("set_name", ["hebi-11", "hebi-16-torque"])
def test_module_kinds_and_masses_match_reference(reg, set_name):
    ms = reg.module_set(set_name)
    for m in ms.modules:
        assert m.kind == KIND[m.name], m.name
        assert m.mass == pytest.approx(MASS[m.name], abs=1e-12), m.name


@pytest.mark.parametrize("set_name", ["hebi-11", "hebi-16-torque"])
def test_joints_match_reference(reg, set_name):
    ms = reg.module_set(set_name)
    peak = {"X5-9": 13.0, "X8-16": 38.0}
    for m in ms.modules:
        if m.kind != "actuator":
            assert m.joint is None
            continue
        assert m.joint.lower == pytest.approx(-math.pi) and m.joint.upper == pytest.approx(math.pi)
        assert m.joint.peak_torque == pytest.approx(peak[m.name])


def test_fixed_transforms_match_reference_frame_rules(hebi16):
    ms = hebi16
    # actuators: output = input translated +z, no rotation
    for name, h in (("X5-9", 0.03105), ("X8-16", 0.0451)):
        np.testing.assert_allclose(ms[name].transform.matrix, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, h], [0, 0, 0, 1]],
                                   atol=1e-15)
    # X5 links: translation (e, -d sin t, d (1 + cos t)), rotation Rx(t), d = 0.02
    for name, e in (("link-0.125", 0.125), ("link-0.25", 0.25), ("link-0.375", 0.375), ("link-0.50", 0.50)):
        T = ms[name].transform.matrix
        np.testing.assert_allclose(T, [[1, 0, 0, e], [0, 1, 0, 0], [0, 0, 1, 0.04], [0, 0, 0, 1]], atol=1e-15)
    for name, e in (("link-0.125-twist", 0.125), ("link-0.25-twist", 0.25), ("link-0.375-twist", 0.375),
                    ("link-0.50-twist", 0.50)):
        np.testing.assert_allclose(ms[name].transform.matrix,
                                   [[1, 0, 0, e], [0, 0, -1, -0.02], [0, 1, 0, 0.02], [0, 0, 0, 1]], atol=1e-15)
    # brackets: X5LightRight (0, -0.043, 0.040) Rx(+pi/2); X5HeavyRightOutside (0, -0.0375, 0.055) Rx(+pi/2)
    np.testing.assert_allclose(ms["bracket-light-right"].transform.matrix,
                               [[1, 0, 0, 0], [0, 0, -1, -0.043], [0, 1, 0, 0.040], [0, 0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(ms["bracket-heavy-right-outside"].transform.matrix,
                               [[1, 0, 0, 0], [0, 0, -1, -0.0375], [0, 1, 0, 0.055], [0, 0, 0, 1]], atol=1e-15)
    # tool: tip 0.05 m along z
    np.testing.assert_allclose(ms["tool"].transform.matrix,
                               [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.05], [0, 0, 0, 1]], atol=1e-15)
    # bases turn the first joint axis: up +z, side +x, down -z (the axis is the z column of the mount)
    np.testing.assert_allclose(ms["base-up"].transform.matrix[:3, 2], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(ms["base-side"].transform.matrix[:3, 2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(ms["base-down"].transform.matrix[:3, 2], [0, 0, -1], atol=1e-15)
    for b in ("base-up", "base-side", "base-down"):
        np.testing.assert_allclose(ms[b].transform.matrix[:3, 3], 0, atol=1e-15)


def test_centres_of_mass_match_reference(hebi16):
    np.testing.assert_allclose(hebi16["X5-9"].com, (-0.0142, -0.0031, 0.0165))
    np.testing.assert_allclose(hebi16["X8-16"].com, (-0.0145, -0.0031, 0.0242))
    np.testing.assert_allclose(hebi16["link-0.50"].com, (0.25, 0, 0.02))
    np.testing.assert_allclose(hebi16["link-0.125-twist"].com, (0.0625, 0, 0.02))
    np.testing.assert_allclose(hebi16["bracket-light-right"].com, (0, -0.0215, 0.02))
    np.testing.assert_allclose(hebi16["bracket-heavy-right-outside"].com, (0, -0.01875, 0.0275))


# -- connection rules -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("set_name", ["hebi-11", "hebi-16-torque"])
def test_connection_rule_matches_reference(reg, set_name):
    ms = reg.module_set(set_name)
    for i, a in enumerate(ms.names):
        for j, b in enumerate(ms.names):
            assert bool(ms.follows[i, j]) == allowed(a, b), f"{a} -> {b}"
        assert list(ms.successors(a)) == [b for b in ms.names if allowed(a, b)]


def test_impossible_connections_are_refused(hebi16):
    for text, bad, prev in [("base-up > X5-9 > X5-9", "X5-9", "X5-9"),
                            ("base-up > X5-9 > link-0.50 > link-0.25", "link-0.25", "link-0.50"),
                            ("base-up > X5-9 > link-0.50 > bracket-light-right", "bracket-light-right", "link-0.50"),
                            ("base-up > X5-9 > bracket-light-right > link-0.50", "link-0.50", "bracket-light-right"),
                            ("base-up > X8-16 > X5-9", "X5-9", "X8-16"),
                            ("base-up > link-0.50", "link-0.50", "base-up"),
                            ("base-up > tool", "tool", "base-up"),
                            ("base-up > base-side", "base-side", "base-up")]:
        with pytest.raises(ValueError) as e:
            Arrangement.parse(hebi16, text)
        assert f"{bad} cannot follow {prev}" in str(e.value), text


# -- arrangements -----------------------------------------------------------------------------------------------------
def test_arrangement_string_round_trip(hebi11, hebi16, rng):
    for ms in (hebi11, hebi16):
        for _ in range(50):
            a = random_arrangement(ms, rng)
            text = str(a)
            assert text == " > ".join(a.names)
            b = Arrangement.parse(ms, text)
            assert b == a and hash(b) == hash(a) and b.indices == a.indices
    a = Arrangement.parse(hebi11, "base-up, X5-9 ,link-0.50>tool")
    assert a.names == ("base-up", "X5-9", "link-0.50", "tool")


def test_valid_next_masks(hebi11):
    ms = hebi11
    names = np.array(ms.names)

    def mask_names(a):
        m = a.valid_next()
        assert m.dtype == bool and m.shape == (11,)
        return set(names[m])

    empty = Arrangement(ms)
    assert mask_names(empty) == {"base-up", "base-side", "base-down"}
    a = Arrangement.parse(ms, "base-side")
    assert mask_names(a) == {"X5-9"}
    a = a.append(ms.index("X5-9"))
    assert mask_names(a) == {"link-0.25", "link-0.25-twist", "link-0.50", "link-0.50-twist", "bracket-light-right",
                             "bracket-heavy-right-outside", "tool"}
    a = a.append(ms.index("link-0.50"))
    assert mask_names(a) == {"X5-9", "tool"}
    assert mask_names(a.append(ms.index("tool"))) == set()
    # 15 modules: the last slot of n_max = 16 must finish the robot
    a15 = Arrangement.parse(ms, "base-up" + " > X5-9 > link-0.25" * 7)
    assert len(a15) == 15 and not a15.complete
    assert mask_names(a15) == {"tool"}
    a16 = a15.append(ms.index("tool"))
    assert len(a16) == 16 and a16.complete and a16.n_joints == 7 and mask_names(a16) == set()
    # children are exactly the masked appends
    kids = a.children()
    assert [k.names[-1] for k in kids] == ["X5-9", "tool"]


def test_one_hot_is_padded_to_n_max(hebi11, hebi16):
    a = Arrangement.parse(hebi11, "base-down > X5-9 > bracket-light-right > X5-9 > tool")
    x = a.one_hot
    assert x.shape == (16, 11)
    expected = np.zeros((16, 11))
    for row, col in enumerate([2, 3, 8, 3, 10]):
        expected[row, col] = 1
    np.testing.assert_array_equal(x, expected)
    b = Arrangement.parse(hebi16, "base-up > X8-16 > link-0.375-twist > tool")
    expected = np.zeros((16, 16))
    for row, col in enumerate([0, 11, 15, 10]):
        expected[row, col] = 1
    np.testing.assert_array_equal(b.one_hot, expected)
    np.testing.assert_array_equal(Arrangement(hebi11).one_hot, np.zeros((16, 11)))


def test_invalid_arrangements_refused_with_clear_message(hebi11):
    ms = hebi11
    with pytest.raises(ValueError, match="starts with a base.*X5-9"):
        Arrangement.parse(ms, "X5-9 > link-0.50 > tool")
    with pytest.raises(KeyError, match="'link-0.3' is not in set hebi-11"):
        Arrangement.parse(ms, "base-up > X5-9 > link-0.3 > tool")
    with pytest.raises(ValueError, match="link-0.25 cannot follow tool.*accepts: nothing"):
        Arrangement(ms, (0, 3, 10, 4))
    with pytest.raises(ValueError, match="more than n_max = 16"):
        Arrangement.parse(ms, "base-up" + " > X5-9 > link-0.25" * 8)
    with pytest.raises(ValueError, match="empty arrangement|no module name at position 0"):
        Arrangement.parse(ms, " > ")
    with pytest.raises(ValueError, match="outside set hebi-11"):
        Arrangement(ms, (0, 3, 11))
    with pytest.raises(ValueError, match="complete arrangement"):
        Robot(Arrangement.parse(ms, "base-up > X5-9 > link-0.50"))


def test_random_arrangement_is_valid_and_has_requested_joints(hebi11, hebi16, rng):
    for ms in (hebi11, hebi16):
        for n in range(1, 8):
            a = random_arrangement(ms, rng, n_joints=n)
            assert a.complete and a.n_joints == n and len(a) <= 16
            assert sum(KIND[x] == "actuator" for x in a.names) == n
            assert KIND[a.names[0]] == "base" and KIND[a.names[-1]] == "end_effector"
            assert all(allowed(x, y) for x, y in zip(a.names, a.names[1:]))


# -- masses and cost --------------------------------------------------------------------------------------------------
def test_mass_and_cost_by_hand(hebi11):
    a = Arrangement.parse(hebi11, "base-up > X5-9 > link-0.50 > X5-9 > link-0.50-twist > X5-9 > "
                                  "bracket-heavy-right-outside > X5-9 > bracket-light-right > X5-9 > link-0.25 > tool")
    # 5 X5-9, two 0.50 links (0.4 * 0.5 + 0.199), one 0.25 link, heavy and light bracket, tool
    m = 5 * 0.360 + 2 * 0.399 + 0.299 + 0.215 + 0.100 + 0.1
    assert m == pytest.approx(3.312)
    assert a.mass == pytest.approx(3.312, abs=1e-12)
    assert a.n_joints == 5
    assert a.cost(0.025, 0.1) == pytest.approx(0.025 * 5 + 0.1 * 3.312, abs=1e-12)
    assert a.cost(0.025, 0.1) == pytest.approx(0.4562, abs=1e-12)
    assert a.cost(1.0, 0.0) == pytest.approx(5.0)
    assert a.cost(0.0, 2.0) == pytest.approx(6.624)
    assert Robot(a).chain.total_mass == pytest.approx(3.312, abs=1e-12)


def test_total_mass_is_sum_of_reference_masses(hebi11, hebi16, rng):
    for ms in (hebi11, hebi16):
        for _ in range(30):
            a = random_arrangement(ms, rng)
            expected = sum(MASS[n] for n in a.names)
            assert a.mass == pytest.approx(expected, abs=1e-12)
            n_j = sum(KIND[n] == "actuator" for n in a.names)
            assert a.cost(0.025, 0.1) == pytest.approx(0.025 * n_j + 0.1 * expected, abs=1e-12)


def test_a_grown_arrangement_is_the_built_one(hebi11, hebi16, rng):
    """Children made by `append` (the searches' way) equal the same sequence built whole: equal, the same floats for
    mass and cost, the same joint count; an append the rules forbid is refused with the full check's message."""
    for ms in (hebi11, hebi16):
        for _ in range(30):
            whole = random_arrangement(ms, rng)
            grown = Arrangement(ms)
            for i in whole.indices:
                grown = grown.append(i)
                built = Arrangement(ms, grown.indices)
                assert grown == built and hash(grown) == hash(built)
                assert type(grown.mass) is float and grown.mass == built.mass  # bit for bit
                assert (grown.n_joints, grown.cost(0.025, 0.1)) == (built.n_joints, built.cost(0.025, 0.1))
    a = Arrangement.parse(hebi11, "base-up > X5-9 > tool")
    with pytest.raises(ValueError, match="cannot follow tool"):
        a.append(hebi11.index("link-0.25"))
    with pytest.raises(ValueError, match="starts with a base"):
        Arrangement(hebi11).append(hebi11.index("X5-9"))
    with pytest.raises(ValueError, match="cannot follow"):
        Arrangement.parse(hebi11, "base-up").append(hebi11.index("base-up"))


def test_task_default_weights_give_eq5_cost(hebi11):
    from modsyn import Target, Task
    task = Task((Target([0.3, 0, 0.3], [0, 0, 1]),))
    a = Arrangement.parse(hebi11, "base-side > X5-9 > link-0.25-twist > X5-9 > tool")
    assert task.cost(a) == pytest.approx(0.025 * 2 + 0.1 * (0.36 * 2 + 0.299 + 0.1), abs=1e-12)


# -- catalogues as data and in Python ---------------------------------------------------------------------------------
MINI = {
    "name": "mini",
    "description": "two joints and a tool",
    "n_max": 7,
    "modules": [
        {"name": "floor", "kind": "base", "output": "m", "mass": 0.0},
        {"name": "motor", "kind": "actuator", "inputs": ["m", "l"], "output": "f",
         "transform": {"xyz": [0, 0, 0.05]}, "mass": 0.3, "joint": {"lower": -1.0, "upper": 2.0, "peak_torque": 5.0}},
        {"name": "arm", "kind": "link", "inputs": ["f"], "output": "l", "transform": {"xyz": [0.2, 0, 0]},
         "mass": 0.15, "com": [0.1, 0, 0]},
        {"name": "grip", "kind": "end_effector", "inputs": ["f", "l"], "output": None, "mass": 0.05},
    ],
}


def _check_mini(ms):
    assert ms.name == "mini" and ms.names == ("floor", "motor", "arm", "grip") and ms.n_max == 7
    assert ms.successors("floor") == ("motor",)
    assert ms.successors("motor") == ("arm", "grip")
    assert ms.successors("arm") == ("motor", "grip")
    assert ms.successors("grip") == ()
    assert ms["motor"].joint.lower == -1.0 and ms["motor"].joint.upper == 2.0 and ms["motor"].joint.peak_torque == 5.0
    a = Arrangement.parse(ms, "floor > motor > arm > motor > grip")
    assert a.mass == pytest.approx(0.8)
    # FK of this chain at q = (0, pi/2): up 0.05, out 0.2 along x, up 0.05; the tip is at (0.2, 0, 0.1)
    T = Robot(a).fk([0.0, math.pi / 2])
    np.testing.assert_allclose(T[:3, 3], [0.2, 0, 0.1], atol=1e-12)
    with pytest.raises(ValueError, match="more than n_max = 7"):
        Arrangement.parse(ms, "floor > motor > arm > motor > arm > motor > arm > grip")


def test_module_set_from_json(tmp_path):
    p = tmp_path / "mini.json"
    p.write_text(json.dumps(MINI))
    _check_mini(ModuleSet.load(p))


def test_module_set_from_yaml(tmp_path):
    p = tmp_path / "mini.yaml"
    p.write_text(yaml.safe_dump(MINI))
    _check_mini(ModuleSet.load(p))


def test_module_set_in_python():
    ms = ModuleSet("mini", [
        Module("floor", "base", (), "m"),
        Module("motor", "actuator", ("m", "l"), "f", Origin((0, 0, 0.05)), mass=0.3,
               joint=Joint(-1.0, 2.0, 5.0)),
        Module("arm", "link", ("f",), "l", Origin((0.2, 0, 0)), mass=0.15, com=(0.1, 0, 0)),
        Module("grip", "end_effector", ("f", "l"), None, mass=0.05),
    ], n_max=7)
    _check_mini(ms)


def test_module_set_save_load_round_trip(tmp_path, hebi16):
    for suffix in (".json", ".yaml"):
        p = tmp_path / f"copy{suffix}"
        hebi16.save(p)
        again = ModuleSet.load(p)
        assert again.names == hebi16.names
        assert again.to_dict() == hebi16.to_dict()
        np.testing.assert_array_equal(again.follows, hebi16.follows)


def test_bad_module_set_files_refused(tmp_path):
    bad = dict(MINI, colour="red")
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(bad))
    with pytest.raises(CatalogueError, match=r"bad\.json: colour: unknown key"):
        ModuleSet.load(p)
    dup = dict(MINI, modules=MINI["modules"] + [MINI["modules"][2]])
    with pytest.raises(ValueError, match="duplicate module name.*arm"):
        ModuleSet.from_dict(dup)
    no_ee = dict(MINI, modules=MINI["modules"][:3])
    with pytest.raises(ValueError, match="needs at least one end_effector"):
        ModuleSet.from_dict(no_ee)
    (tmp_path / "syntax.yaml").write_text("name: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        ModuleSet.load(tmp_path / "syntax.yaml")


def test_extends_appends_to_the_parent(tmp_path, hebi11):
    child = {"name": "hebi-11-plus", "extends": "hebi-11",
             "modules": [{"name": "stub", "kind": "link", "inputs": ["actuator-output"], "output": "link-output",
                          "transform": {"xyz": [0.1, 0, 0]}, "mass": 0.05}]}
    p = tmp_path / "plus.yaml"
    p.write_text(yaml.safe_dump(child))
    ms = ModuleSet.load(p, resolve=lambda name: {"hebi-11": hebi11}[name])
    assert list(ms.names) == HEBI11_NAMES + ["stub"]
    assert ms.successors("X5-9")[-1] == "stub" and "X5-9" in ms.successors("stub")
    with pytest.raises(ValueError, match="extends"):
        ModuleSet.load(p)  # no way to look the parent up

    # through the plugin manager, as a third-party package would ship it
    class Plugin:
        @hookimpl
        def modsyn_module_sets(self):
            return [p]

    reg = Registry(make_plugin_manager([Plugin()]))
    assert {"hebi-11", "hebi-16-torque", "hebi-11-plus"} <= set(reg.module_set_names())
    assert list(reg.module_set("hebi-11-plus").names) == HEBI11_NAMES + ["stub"]


def test_hebi16_extends_hebi11(hebi11, hebi16):
    assert hebi16.modules[:11] == hebi11.modules
    for i in range(11):
        for j in range(11):
            assert hebi16.follows[i, j] == hebi11.follows[i, j]


# -- the synthetic catalogue of the scaling study ---------------------------------------------------------------------
def test_synthetic_catalogue_is_the_documented_one(reg):
    from modsyn.synthetic import synthetic
    ms = reg.module_set("synthetic-30-torque")
    assert ms.to_dict() == synthetic(30).to_dict(), "shipped JSON is stale: run python -m modsyn.synthetic"
    kinds = [m.kind for m in ms.modules]
    assert [kinds.count(k) for k in ("base", "actuator", "link", "bracket", "end_effector")] == [3, 6, 14, 6, 1]
    # the six X-series actuators with the reference's peak torques and masses
    peak = {m.name: (m.joint.peak_torque, m.mass) for m in ms.modules if m.kind == "actuator"}
    assert peak == {"X5-1": (2.5, 0.315), "X5-4": (7.0, 0.335), "X5-9": (13.0, 0.360), "X8-3": (7.0, 0.460),
                    "X8-9": (20.0, 0.480), "X8-16": (38.0, 0.500)}
    # 7 extensions evenly from 0.10 to 0.50 m, each straight and twisted; mass 0.4 e + 0.199 (the reference's rule)
    links = [m for m in ms.modules if m.kind == "link"]
    ext = sorted({m.transform.matrix[0, 3] for m in links})
    np.testing.assert_allclose(ext, [0.1, 0.167, 0.233, 0.3, 0.367, 0.433, 0.5])
    for m in links:
        e = m.transform.matrix[0, 3]
        assert m.mass == pytest.approx(0.4 * e + 0.199)
        twisted = m.name.endswith("-twist")
        np.testing.assert_allclose(m.transform.matrix[:3, :3],
                                   [[1, 0, 0], [0, 0, -1], [0, 1, 0]] if twisted else np.eye(3), atol=1e-15)
    # the interface rules by kind
    by_name = {m.name: m.kind for m in ms.modules}
    for i, a in enumerate(ms.names):
        for j, b in enumerate(ms.names):
            assert bool(ms.follows[i, j]) == (by_name[b] in RULE[by_name[a]]), f"{a} -> {b}"


def test_synthetic_catalogue_sizes():
    from modsyn.synthetic import FIXED, synthetic
    assert FIXED == 16
    for n in (17, 18, 23, 40):
        ms = synthetic(n)
        assert len(ms) == n and ms.name == f"synthetic-{n}-torque"
        assert len(set(ms.names)) == n
    with pytest.raises(ValueError, match="more than 16 module types"):
        synthetic(16)


def test_random_kit_options_keep_the_default_stream_and_do_what_they_say():
    """With its defaults random_kit draws the kits stored for the benchmark (the first before torque_share and
    pedestals existed, the second in session 17); torque_share sets which kits check torque; pedestals lifts made-up
    mounts, and only them."""
    from pathlib import Path
    from modsyn.synthetic import KIT_RANGES, MOUNTS, random_kit
    for seed in (9001, 9002, 9003):
        stored = ModuleSet.load(Path(__file__).parents[1] / "bench" / "catalogues" / f"kit-heldout-{seed}.json")
        assert random_kit(np.random.default_rng(seed), f"kit-heldout-{seed}").to_dict() == stored.to_dict()
    assert all("torque" in random_kit(np.random.default_rng(s), "k", torque_share=1.0).checks for s in range(20))
    assert not any(random_kit(np.random.default_rng(s), "k", torque_share=0.0).checks for s in range(20))
    lo, hi = KIT_RANGES["pedestal_height"]
    lifted = level = 0
    for s in range(40):
        for m in random_kit(np.random.default_rng(s), "k", pedestals=1.0).modules:
            if m.kind != "base":
                continue
            made_up = m.transform.rpy not in MOUNTS.values()  # HEBI's mounts are level or turned exactly
            x, y, z = m.transform.xyz
            assert x == y == 0.0 and (lo <= z <= hi if made_up else z == 0.0), (m.transform, m.description)
            lifted += made_up
            level += not made_up
    assert lifted >= 10 and level >= 10
    with pytest.raises(ValueError, match="pedestals must be within"):
        random_kit(np.random.default_rng(0), "k", pedestals=1.5)


def test_hebi_share_sets_the_share_of_kits_made_of_hebi_parts_only():
    """hebi_share=1: every part of every kit is HEBI's (level or exactly turned mounts, nothing made up); 0: the
    parts of every kit are mixed one by one, so a kit of HEBI's parts only is rare; 0.5 is the default stream."""
    from modsyn.synthetic import MOUNTS, random_kit

    def hebi_only(ms):
        return not any(m.description.startswith(("generic", "broad")) or
                       (m.kind == "base" and m.transform.rpy not in MOUNTS.values()) for m in ms.modules)

    assert all(hebi_only(random_kit(np.random.default_rng(s), "k", hebi_share=1.0)) for s in range(40))
    assert sum(hebi_only(random_kit(np.random.default_rng(s), "k", hebi_share=0.0)) for s in range(40)) <= 4
    assert 10 <= sum(hebi_only(random_kit(np.random.default_rng(s), "k")) for s in range(40)) <= 30
    assert all(random_kit(np.random.default_rng(s), "k", hebi_share=0.5).to_dict() ==
               random_kit(np.random.default_rng(s), "k").to_dict() for s in range(10))
    with pytest.raises(ValueError, match="hebi_share must be within"):
        random_kit(np.random.default_rng(0), "k", hebi_share=1.2)


def test_broad_kits_have_spacers_and_brackets_turned_about_any_axis_and_mounts_of_any_tilt():
    """broad=1: every made-up bracket is a spacer (no turn), a right angle about a horizontal axis, or any turn;
    made-up mounts tilt their first axis between the default's near-upright, side and down ones, which broad=0
    never does. Measured on the modules' own transforms."""
    from modsyn.module import rpy_matrix
    from modsyn.synthetic import MOUNTS, random_kit

    def off_axis_share(broad):  # of made-up mounts whose first joint axis is 30-60 or 120-150 degrees from +z
        tilts = [np.degrees(np.arccos(np.clip(rpy_matrix(m.transform.rpy)[2, 2], -1, 1)))
                 for s in range(60) for m in random_kit(np.random.default_rng(s), "k", broad=broad).modules
                 if m.kind == "base" and m.transform.rpy not in MOUNTS.values()]
        tilts = np.array(tilts)
        return np.mean(((tilts > 30) & (tilts < 60)) | ((tilts > 120) & (tilts < 150)))

    turns = set()
    for s in range(60):
        for m in random_kit(np.random.default_rng(s), "k", broad=1.0).modules:
            if m.kind != "bracket" or not m.description.startswith("broad"):
                continue
            R = rpy_matrix(m.transform.rpy)
            angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))  # how far the frame turns
            turn = m.description.split("(")[1].split()[0]
            turns.add(turn)
            if turn == "none":
                assert angle < 1e-6
            elif turn == "quarter":
                assert abs(angle - 90) < 1e-6 and abs(np.linalg.norm(R[:, 2] - [0, 0, 1]) - np.sqrt(2)) < 1e-6
    assert turns == {"none", "quarter", "any"}
    assert off_axis_share(1.0) > 0.15 and off_axis_share(0.0) == 0.0
    with pytest.raises(ValueError, match="broad must be within"):
        random_kit(np.random.default_rng(0), "k", broad=-0.1)
