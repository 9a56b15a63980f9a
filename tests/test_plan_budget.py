"""A plan call's iteration budget (``PlanOptions.iteration_budget``, the expert's
``plan_iteration_budget``): it bounds the SCvx iterations of the whole call, fallback chain included,
returns the best usable plan of the solves made, and leaves a plan that fits within it unchanged;
and ``ParafoilPlanner.prepare``, which builds every formulation before the first flight."""

import math

import numpy as np
import pytest

from agents.expert import ExpertSettings
from guidance.planner import ParafoilPlanner, PlanOptions
from titan_physics.dynamics import Model
from titan_physics.frames import quat_from_euler


def _state(r_ned):
    x = np.zeros(15)
    x[0:3] = r_ned
    x[3:6] = [0.0, 9.0, 8.0]
    x[6:10] = quat_from_euler(0.0, 0.0, math.pi / 2)
    return x


@pytest.fixture(scope="module")
def planner():
    return ParafoilPlanner(Model.build())


def _iterations(planner):
    return planner.last_iterations


@pytest.mark.parametrize("budget", [0, -3, 2.5, "10", 10001])
def test_bad_budgets_are_refused(budget):
    with pytest.raises(ValueError, match="iteration_budget"):
        PlanOptions(iteration_budget=budget)
    with pytest.raises(ValueError, match="plan_iteration_budget"):
        ExpertSettings(plan_iteration_budget=budget)


@pytest.mark.parametrize("cap", [0, 1.5, None])
def test_bad_replan_caps_are_refused(cap):
    with pytest.raises(ValueError, match="replan_iterations"):
        ExpertSettings(replan_iterations=cap)


def test_the_out_of_reach_chain_stops_at_the_budget(planner):
    """The far start (424 m out) runs the whole out-of-reach chain unbounded (some 150 iterations
    over 12 solves); with a budget of 15 the call spends exactly 15 and returns a usable plan."""
    x0 = _state([300.0, 300.0, -183.0])
    free = planner.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0))
    spent_free = _iterations(planner)
    assert not free.budget_spent and spent_free > 15
    bounded = planner.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0, iteration_budget=15))
    assert _iterations(planner) == 15 and bounded.budget_spent
    assert bounded.usable and not bounded.reachable
    assert bounded.solves < free.solves


def test_a_plan_within_its_budget_is_unchanged(planner):
    x0 = _state([-7.0, 9.0, -183.0])
    free = planner.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0))
    spent = _iterations(planner)
    same = planner.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0, iteration_budget=spent))
    assert not same.budget_spent and _iterations(planner) == spent
    np.testing.assert_array_equal(same.X, free.X)
    np.testing.assert_array_equal(same.U, free.U)


def test_a_budget_of_one_iteration_returns_that_iterate_flagged(planner):
    """One iteration from the constant-brake guess does not reach the target, so the unbounded call
    would go on to the out-of-reach chain; with a budget of one the call stops and says so."""
    plan = planner.plan(_state([-7.0, 9.0, -183.0]), np.zeros(3), options=PlanOptions(iteration_budget=1))
    assert _iterations(planner) == 1 and plan.solves == 1
    assert plan.budget_spent and not plan.reachable


def test_prepare_builds_every_formulation_and_changes_no_plan(planner):
    """``prepare`` builds the six formulations (three trust-region variants x two landings) that the
    plan calls use, the out-of-reach chain's included, so no plan call builds one afterwards; the
    plans are those of a planner without it."""
    prepared = ParafoilPlanner(Model.build())
    assert prepared.prepare(_state([-7.0, 9.0, -183.0])) == 6
    built = set(prepared.solver.formulations())
    assert {key[-1] for key in built} == {"target", "min_error"}
    assert {key[2:4] for key in built} == {("penalized", 1e-3), ("penalized", 0.1), ("adaptive", 1e-3)}
    x0 = _state([-7.0 * 0.8, 9.0 * 0.8, -183.0 * 0.8])
    a = prepared.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0))
    assert set(prepared.solver.formulations()) == built
    b = planner.plan(x0, np.zeros(3), options=PlanOptions(first_replan=3.0))
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.U, b.U)
