"""Bounded best-first, the `anytime` searcher and the certified lower bound, against the brute-forced optimum of the
small tasks (tests/small_tasks.py) and the connection rule enumerated directly."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import small_tasks as st
from modsyn.arrangement import Arrangement
from modsyn.bounds import Completions, Pruner, max_joints_of
from modsyn.cli import main
from modsyn.registry import registry
from modsyn.search import Budget, optimality_gap, search
from modsyn.task import Target, Task
from modsyn_plugins.best_first import neighbours

TASK_NAMES = list(st.TASKS)


def run(name, searcher, heuristic, budget):
    ms, task, evaluators = st.small_task_setup(name)
    reg = registry()
    seen = {}
    result = search(task, ms, searcher, st.stack_for(evaluators), reg.heuristic(heuristic) if heuristic else None,
                    budget, on_progress=lambda ctx: seen.setdefault("ctx", ctx))
    return result, seen.get("ctx")


def prefixes(a: Arrangement):
    return [Arrangement(a.module_set, a.indices[:k]) for k in range(1, len(a) + 1)]


def searchers():
    reg = registry()
    return [("best-first", {}, "none"), ("best-first", {"bound": True}, "ha-nlp"), ("anytime", {}, "ha-nlp"),
            ("best-first", {"bound": True, "probe": True}, "ha-nlp"), ("anytime", {"probe": True}, "none"),
            ("best-first", {"bound": True, "dives": True}, "ha-nlp"),
            ("anytime", {"improve": "neighbours,frontier,sweep", "restart": True}, "none"), ("exhaustive", {}, None),
            ("genetic", {"population": 8}, None),
            # the shipped universal file (no own network for the reduced catalogues): a portfolio whose dives take
            # turns in an open set each (best-first's Turns)
            ("best-first", {"bound": True}, "dqn"), ("anytime", {"restart": True}, "dqn")], reg


# -- the dynamic programming over the connection rule, against the enumeration ---------------------------------------
def test_completion_tables_agree_with_the_enumeration():
    ms, task, _ = st.small_task_setup("torque")
    every = st.enumerate_complete(ms)
    dp = Completions.of(ms)
    off = dp.offsets
    assert max_joints_of(ms) == max(a.n_joints for a in every)
    assert dp.max_cost(task.w_joints, task.w_mass) == pytest.approx(max(task.cost(a) for a in every), abs=1e-12)
    assert dp.max_cost(0.0, 0.0) == 0.0
    rng = np.random.default_rng(0)
    for p in {p for a in every for p in prefixes(a)}:
        below = [b for b in every if b.indices[:len(p)] == p.indices]
        appended = [(sum(off[i] for i in b.indices[len(p):]), task.cost(b) - task.cost(p)) for b in below]
        last = p.indices[-1]
        assert dp.count(last, len(p)) == len(below)
        assert dp.max_reach(last, len(p)) == pytest.approx(max(o for o, _ in appended), abs=1e-12)
        for need in rng.uniform(0, 1.2 * max(o for o, _ in appended) + 0.1, 4):
            fits = [c for o, c in appended if o >= need]
            least = dp.least_cost(last, len(p), task.w_joints, task.w_mass, need)
            assert least == (pytest.approx(min(fits), abs=1e-12) if fits else math.inf)


# -- bounded best-first ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TASK_NAMES)
def test_bounded_best_first_proves_the_brute_force_optimum_with_fewer_evaluations(name):
    ms, task, optimum, evaluations = st.small_task(name)
    reg = registry()
    budget = Budget(evaluations=len(evaluations))
    plain, _ = run(name, reg.searcher("best-first"), "ha-nlp", budget)
    bounded, _ = run(name, reg.searcher("best-first", bound=True), "ha-nlp", budget)
    exhaustive, _ = run(name, reg.searcher("exhaustive"), None, budget)
    assert bounded.best.cost == pytest.approx(exhaustive.best.cost, abs=1e-12)
    assert bounded.best.cost == pytest.approx(optimum, abs=1e-12)
    assert evaluations[bounded.best.arrangement].feasible
    # it ran out of nodes, not of budget: the bound closed on the optimum
    assert bounded.stopped_by == "exhausted" and bounded.gap == 0.0
    assert bounded.lower_bound == pytest.approx(optimum, abs=1e-12)
    # plain Algorithm 1 evaluates the whole tree to be sure; the bounded search a fraction of it
    assert plain.evaluations == len(evaluations)
    assert bounded.evaluations < plain.evaluations / 3
    # before the first robot only the necessary checks prune, so it comes no later
    assert bounded.first_feasible.evaluations <= plain.first_feasible.evaluations
    pruned = bounded.stats["pruned_nodes"]
    assert pruned["incumbent"] + sum(pruned[c] for c in ("length", "base", "torque")) > 0


# -- the certified lower bound ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TASK_NAMES)
def test_the_bound_is_certified_at_every_budget(name):
    """Every arrangement cheaper than the reported bound was evaluated infeasible or fails a necessary check (on
    itself or a prefix); so the bound never exceeds the brute-forced optimum, at any budget, for any searcher."""
    ms, task, optimum, evaluations = st.small_task(name)
    pruner = Pruner(task, ms, st.small_task_setup(name)[2])
    ruled_out = {a for a in evaluations if any(pruner.reason(p) for p in prefixes(a))}
    table, reg = searchers()
    bit = 0
    for sname, opts, heuristic in table:
        for n in (2, 5, 10_000):
            result, ctx = run(name, reg.searcher(sname, **opts), heuristic, Budget(evaluations=n))
            lb = result.lower_bound
            assert lb is not None and lb <= optimum + 1e-12, (sname, n, lb, optimum)
            assert all(b <= optimum + 1e-12 for _, _, b in result.bound_history), (sname, n)
            for a, ev in evaluations.items():
                if task.cost(a) < lb - 1e-12:
                    assert a in ruled_out or (a in ctx.cache and not ctx.cache[a].feasible), (sname, n, a)
            if result.feasible:
                assert result.gap == optimality_gap(result.best.cost, lb) >= 0
            bit += lb > pruner.root_bound() + 1e-9
    assert bit, "no searcher ever raised the bound above the root's: the test says nothing"


@pytest.mark.parametrize("name", TASK_NAMES)
def test_anytime_exhausts_a_small_task_with_gap_zero(name):
    ms, task, optimum, evaluations = st.small_task(name)
    for heuristic, opts in (("none", {}), ("ha-nlp", {}), ("ha-nlp", {"improve": "neighbours,frontier,sweep"}),
                            ("none", {"prove": True}), ("ha-nlp", {"probe": True}), ("ha-nlp", {"dives": True}),
                            ("none", {"dives": True, "restart": True}), ("dqn", {}), ("dqn", {"restart": True})):
        searcher = registry().searcher("anytime", **opts)
        if heuristic == "dqn":  # the shipped universal portfolio, so its open sets take turns
            assert registry().heuristic("dqn").turns(ms, task) == (1, 2)
        result, _ = run(name, searcher, heuristic, Budget(evaluations=len(evaluations)))
        assert result.best.cost == pytest.approx(optimum, abs=1e-12)
        assert result.stopped_by == "exhausted"
        assert result.gap == 0.0 and result.lower_bound == pytest.approx(optimum, abs=1e-12)
        assert result.proven is not None and result.proven[1] == result.evaluations
        assert result.summary()["gap"] == 0.0


@pytest.mark.parametrize("name", TASK_NAMES)
def test_dives_evaluate_every_robot_once_and_each_after_at_most_a_path_of_expansions(name):
    """best-first with dives, unbounded, exhausts a small task: every complete arrangement evaluated exactly once
    (none lost, none twice), each after no more expansions than a path from the root holds."""
    ms, task, _, _ = st.small_task(name)
    every = st.enumerate_complete(ms)
    reg = registry()
    expansions, per_evaluation = [0], []

    class Counting:  # the `none` heuristic, counting the expansions it scores
        def __init__(self):
            self.inner = reg.heuristic("none")

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def score(self, parent, children, task):
            expansions[0] += 1
            return self.inner.score(parent, children, task)

    class Stack:  # the task's evaluator stack, noting the expansions since the last evaluation
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def evaluate(self, *args, **kwargs):
            per_evaluation.append(expansions[0])
            expansions[0] = 0
            return self.inner.evaluate(*args, **kwargs)

    _, _, evaluators = st.small_task_setup(name)
    result = search(task, ms, reg.searcher("best-first", dives=True), Stack(st.stack_for(evaluators)), Counting(),
                    Budget(evaluations=10 * len(every)))
    assert result.stopped_by == "exhausted"
    assert result.evaluations == len(every) == len(per_evaluation)
    assert max(per_evaluation) <= ms.n_max


def test_prove_budget_stops_at_gap_zero():
    """Exhaustive told to go on past its first robot still stops once the bound meets it, when asked to prove."""
    _, _, optimum, evaluations = st.small_task("torque")
    reg = registry()
    result, _ = run("torque", reg.searcher("exhaustive", stop_at_first=False), None, Budget(prove=True))
    assert result.stopped_by == "proven" and result.gap == 0.0
    assert result.best.cost == pytest.approx(optimum, abs=1e-12)
    going_on, _ = run("torque", reg.searcher("exhaustive", stop_at_first=False), None,
                      Budget(evaluations=len(evaluations)))
    assert going_on.evaluations > result.evaluations
    with pytest.raises(ValueError):
        Budget()


def test_a_search_that_rules_out_everything_says_so():
    """Targets 5 m away: no arrangement passes the length check, so the bound is infinite and none is evaluated."""
    ms, _, _ = st.small_task_setup("reach")
    task = Task((Target((5.0, 0.0, 0.0), (1.0, 0.0, 0.0)),), name="far")
    result = search(task, ms, registry().searcher("anytime"), st.stack_for(["casadi-ik"]),
                    registry().heuristic("none"), Budget(evaluations=100))
    assert result.evaluations == 0 and result.lower_bound == math.inf
    summary = result.summary()
    assert summary["proven_infeasible"] is True and summary["lower_bound"] is None and summary["gap"] is None
    json.dumps(summary, allow_nan=False)


# -- the neighbourhood -------------------------------------------------------------------------------------------------
def test_neighbours_are_cheaper_valid_unevaluated_and_near():
    ms, _, _ = st.small_task_setup("reach")
    task = Task((Target((0.2, 0.0, 0.15), (1.0, 0.0, 0.0)),), name="near")
    incumbent = Arrangement.parse(ms, "base-up > X5-9 > link-0.50-twist > X5-9 > link-0.25 > X5-9 > tool")

    class Ctx:
        cache = {Arrangement.parse(ms, "base-up > X5-9 > link-0.25 > X5-9 > link-0.25 > X5-9 > tool"): None}

    Ctx.task = task
    pruner = Pruner(task, ms)
    one, two = neighbours(incumbent, pruner, Ctx, 1), neighbours(incumbent, pruner, Ctx, 2)
    names1, names2 = {str(a) for a in one}, {str(a) for a in two}
    # a pair dropped; a bracket for a link (lighter); both at once
    assert "base-up > X5-9 > link-0.25 > X5-9 > tool" in names1
    assert "base-up > X5-9 > bracket-light-right > X5-9 > link-0.25 > X5-9 > tool" in names1
    assert "base-up > X5-9 > bracket-light-right > X5-9 > link-0.25 > tool" in names2 - names1
    # the evaluated one is left out, and nothing is as expensive as the incumbent or fails a check
    assert "base-up > X5-9 > link-0.25 > X5-9 > link-0.25 > X5-9 > tool" not in names1 | names2
    for a in one + two:
        assert a.complete and task.cost(a) < task.cost(incumbent) and pruner.reason(a) is None
        assert a not in Ctx.cache
    assert len(names1) == len(one) and len(names2) == len(two)


# -- the command line ------------------------------------------------------------------------------------------------
def test_search_prove_reports_bound_and_gap(tmp_path):
    ms, task, optimum, _ = st.small_task("table")
    ms.save(tmp_path / "kit.json")
    task.save(tmp_path / "task.json")
    res = CliRunner().invoke(main, ["search", str(tmp_path / "task.json"), "--set", str(tmp_path / "kit.json"),
                                    "--searcher", "anytime", "--heuristic", "none", "--prove", "--no-pictures",
                                    "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    assert result["cost"] == pytest.approx(optimum, abs=1e-12)
    assert result["lower_bound"] == pytest.approx(optimum, abs=1e-12) and result["gap"] == 0.0
    assert result["budget"]["seconds"] is None  # --prove alone sets no time limit
    assert "gap 0%" in res.output and f"bound {optimum:.4f}" in res.output
