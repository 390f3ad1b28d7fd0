"""`portfolio`: members taking turns on one search, against each member run alone on the brute-forced small tasks."""
from __future__ import annotations

import pytest

import small_tasks as st
from modsyn.interfaces import OptionError
from modsyn.registry import registry
from modsyn.search import Budget, search

TASK_NAMES = list(st.TASKS)


def first(name, searcher, heuristic="ha-nlp"):
    ms, task, _, evaluations = st.small_task(name)
    _, _, evaluators = st.small_task_setup(name)
    reg = registry()
    return search(task, ms, searcher, st.stack_for(evaluators), reg.heuristic(heuristic),
                  Budget(evaluations=len(evaluations), first=True))


@pytest.mark.parametrize("name", TASK_NAMES)
def test_the_first_robot_comes_within_twice_the_better_members_evaluations(name):
    reg = registry()
    alone = {m: first(name, reg.searcher(m)) for m in ("anytime", "genetic")}
    together = first(name, reg.searcher("portfolio", members="anytime,genetic"))
    assert together.first_feasible is not None
    best = min(r.first_feasible.evaluations for r in alone.values() if r.first_feasible)
    # taking turns, a member's k-th new evaluation comes by the portfolio's 2k-th (a robot the other already
    # evaluated is answered from the cache, uncounted, which can only come sooner)
    assert together.first_feasible.evaluations <= 2 * best


@pytest.mark.parametrize("name", TASK_NAMES[:2])
def test_a_portfolio_goes_on_after_a_member_ends_and_its_exhaustive_member_finds_the_optimum(name):
    ms, task, optimum, evaluations = st.small_task(name)
    _, _, evaluators = st.small_task_setup(name)
    reg = registry()
    result = search(task, ms, reg.searcher("portfolio", members="genetic,exhaustive"), st.stack_for(evaluators),
                    None, Budget(evaluations=10 * len(evaluations)))
    assert result.stopped_by == "exhausted"  # both members ended, whichever first
    assert result.best.cost == pytest.approx(optimum, abs=1e-12)


@pytest.mark.parametrize("members, problem", [("genetic", "at least two"), ("portfolio,genetic", "itself"),
                                               ("genetic,nonesuch", "nonesuch")])
def test_bad_members_are_refused_by_name(members, problem):
    with pytest.raises((OptionError, Exception), match=problem):
        registry().searcher("portfolio", members=members)
