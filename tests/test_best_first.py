"""Best-first search (Algorithm 1) with the `none` and `ha-nlp` heuristics, and `modsyn search` end to end."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import UrdfCheck
from small_tasks import small_task, stack_for
from modsyn import Task
from modsyn.cli import main
from modsyn.registry import registry
from modsyn.search import Budget, search

EXAMPLES = Path(__file__).parent.parent / "examples"
SMALL = ("reach", "table", "torque")


def run_best_first(name, heuristic, budget=None, seed=0):
    ms, task, optimum, evaluations = small_task(name)
    reg = registry()
    stack = stack_for(next(iter(evaluations.values())).evaluators)
    budget = budget or Budget(evaluations=len(evaluations))
    return search(task, ms, reg.searcher("best-first"), stack, reg.heuristic(heuristic), budget, seed), optimum


@pytest.mark.parametrize("name", SMALL)
def test_uniform_cost_returns_the_brute_force_optimum(name):
    result, optimum = run_best_first(name, "none")
    assert result.feasible
    assert result.best.cost == pytest.approx(optimum, abs=1e-12)
    # by increasing cost, so the first feasible robot found is already the optimum
    assert result.first_feasible.cost == pytest.approx(optimum, abs=1e-12)


def test_ha_nlp_is_feasible_and_needs_fewer_evaluations_than_uniform_cost():
    fewer = 0
    for name in SMALL:
        ha, optimum = run_best_first(name, "ha-nlp")
        none, _ = run_best_first(name, "none")
        assert ha.feasible, name
        assert ha.best.cost >= optimum - 1e-12
        assert ha.first_feasible.evaluations <= none.first_feasible.evaluations, name
        fewer += ha.first_feasible.evaluations < none.first_feasible.evaluations
    assert fewer >= 1


def test_no_arrangement_is_evaluated_twice():
    ms, task, _, evaluations = small_task("reach")
    reg = registry()
    stack = stack_for(("casadi-ik",))
    seen = []
    original = stack.evaluate
    stack.evaluate = lambda a, t, **kw: (seen.append(a), original(a, t, **kw))[1]
    search(task, ms, reg.searcher("best-first"), stack, reg.heuristic("none"), Budget(evaluations=len(evaluations)))
    assert len(seen) == len(set(seen)) == len(evaluations)  # the whole tree, each complete robot once


def test_same_seed_same_result():
    a, _ = run_best_first("table", "ha-nlp", Budget(evaluations=6), seed=3)
    b, _ = run_best_first("table", "ha-nlp", Budget(evaluations=6), seed=3)
    assert [e.arrangement for e in a.history] == [e.arrangement for e in b.history]
    assert a.evaluations == b.evaluations


def test_ha_nlp_remaining_reach_bounds_what_modules_can_add():
    from modsyn_plugins.heuristic_ha_nlp import HaNLP
    from modsyn import Arrangement
    ms = registry().module_set("hebi-11")
    # 15 modules leave one slot, which only the tool can fill: the bound is its 0.05 m tip offset
    a = Arrangement.parse(ms, "base-up > X5-9 > link-0.25 > X5-9 > link-0.25 > X5-9 > link-0.25 > X5-9 > link-0.25 "
                              "> X5-9 > link-0.25 > X5-9 > link-0.25 > X5-9 > link-0.25")
    assert len(a) == 15
    assert HaNLP.remaining_reach(a) == pytest.approx(0.05)  # only the tool fits
    b = Arrangement.parse(ms, "base-up > X5-9")
    # 14 slots: best is 6 x (link-0.50 + X5-9) then link-0.50 then the tool, offsets summed
    link = np.hypot(0.5, 0.04)
    assert HaNLP.remaining_reach(b) == pytest.approx(7 * link + 6 * 0.03105 + 0.05)


# -- modsyn search end to end ----------------------------------------------------------------------------------------
def run_cli(tmp_path, *args):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["search", *args, "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, json.loads((out / "result.json").read_text())


def check_claims(out, result, task):
    """result.json is true: the URDF's tip at the reported angles reaches each target; coal finds no penetration."""
    check = UrdfCheck(out / "robot.urdf", task.obstacles)
    assert result["feasible"] is True
    for target, r in zip(task.targets, result["targets"]):
        assert r["reached"] is True
        ep, ea = check.errors(r["joint_angles"], target)
        assert ep <= task.eps_p and ea <= task.eps_n
        assert check.within_limits(r["joint_angles"])
        assert check.collisions(r["joint_angles"]) == []


@pytest.mark.parametrize("args", [
    ["--searcher", "best-first", "--heuristic", "none", "--max-evaluations", "400"],
    ["--searcher", "best-first", "--heuristic", "ha-nlp", "--max-evaluations", "3"],
    ["--searcher", "genetic", "--max-evaluations", "150"],
    ["--searcher", "exhaustive", "--max-evaluations", "400"],
], ids=["best-first+none", "best-first+ha-nlp", "genetic", "exhaustive"])
def test_each_searcher_designs_a_true_robot_for_the_example(tmp_path, args):
    task_file = EXAMPLES / "reach-three.json"
    out, result = run_cli(tmp_path, str(task_file), "--set", "hebi-11", "--time-limit", "120", *args)
    task = Task.load(task_file)
    check_claims(out, result, task)
    first, best = result["first_feasible"], result["best"]
    assert first["evaluations"] <= result["evaluations"] and best["cost"] <= first["cost"]
    assert result["history"][-1]["cost"] == best["cost"] == pytest.approx(result["cost"])
    names = {p["name"] for p in [result["plugins"]["searcher"], *result["plugins"]["evaluators"]]}
    assert args[1] in names and "casadi-ik" in names
    assert all(p["version"] for p in result["plugins"]["evaluators"])
    assert (out / "robot.png").stat().st_size > 10_000
    assert "modsyn-scene" in (out / "robot.html").read_text()


def test_a_three_second_search_stops_on_time_and_says_so(tmp_path):
    out, result = run_cli(tmp_path, str(EXAMPLES / "shelf-pick.json"), "--searcher", "best-first", "--heuristic",
                          "none", "--time-limit", "3", "--no-pictures")
    assert result["stopped_by"] == "time"  # how soon after its limit it stops: bench/time_limit.py
    assert result["budget"] == {"seconds": 3.0, "evaluations": None}


def test_an_infeasible_answer_is_marked(tmp_path):
    out, result = run_cli(tmp_path, str(EXAMPLES / "shelf-pick.json"), "--heuristic", "none", "--max-evaluations",
                          "5", "--no-pictures")
    assert result["feasible"] is False and result["first_feasible"] is None
    assert "no feasible robot" in result["note"]


def _expansions_limited(heuristic, expansions):
    """The heuristic, ending the search (as a spent budget does) when it is asked to score more than `expansions`
    nodes' children: an expansion budget, which no plugin has, so that both forms get the same work."""
    from modsyn.search import BudgetExhausted
    score, calls = heuristic.score, [0]

    def limited(parent, children, task):
        calls[0] += 1
        if calls[0] > expansions:
            raise BudgetExhausted
        return score(parent, children, task)
    heuristic.score = limited
    return heuristic


def test_ha_nlp_default_designs_a_robot_where_the_bound_faithful_form_evaluates_none(urdf_check):
    """Ten targets made by FK of a known 3-joint arm, the full hebi-11 catalogue (n_max 16): the shortfall form's
    remaining-reach bound exceeds every target distance, so it orders by partial cost and evaluates no complete robot
    in 300 expansions; the default (cost-to-go) designs a feasible robot within them, re-checked from its URDF."""
    from small_tasks import _fk_targets
    from modsyn import Arrangement
    from modsyn.robot import Robot
    reg = registry()
    ms = reg.module_set("hebi-11")
    maker = Arrangement.parse(ms, "base-up > X5-9 > bracket-light-right > X5-9 > link-0.50-twist > X5-9 > link-0.25 "
                                  "> tool")
    task = Task(_fk_targets(maker, 3, (), n=10), name="fk-ten")
    results = {}
    for form in ("shortfall", "cost-to-go"):
        h = _expansions_limited(reg.heuristic("ha-nlp", form=form), 300)
        results[form] = search(task, ms, reg.searcher("best-first"), stack_for(("casadi-ik",)), h,
                               Budget(evaluations=1000, first=True))
    assert results["shortfall"].evaluations == 0
    found = results["cost-to-go"]
    assert found.feasible
    check = urdf_check(Robot(found.best.arrangement))
    for target, r in zip(task.targets, found.best.targets):
        ep, ea = check.errors(r.joint_angles, target)
        assert ep <= task.eps_p and ea <= task.eps_n
        assert check.within_limits(r.joint_angles) and check.collisions(r.joint_angles) == []
