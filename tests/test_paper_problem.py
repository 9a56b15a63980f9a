"""The paper's guidance problem: Jacobians, the printed moment bounds, the feasible variant, CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from guidance.discretize import discretize
from guidance.paper import (
    PRINTED_M_MIN,
    PaperParams,
    PaperProblem,
    PaperStoppingRule,
    dcm_GB,
    moment_bound_infeasibility,
    moment_bound_subproblem_status,
    q_G_to_NED,
    sensitivity_cases,
    solve_case,
)
from guidance.paper_cli import main
from guidance.scvx import SCvxSettings, SCvxSolver, SolveStatus, check_jacobians

K_FAST = 15


def _random_state(rng, N):
    X = rng.normal(size=(N, 13))
    X[:, 6:10] /= np.linalg.norm(X[:, 6:10], axis=1, keepdims=True)
    return X, rng.normal(size=(N, 6)) * 100


def test_analytic_jacobians_match_finite_differences():
    rng = np.random.default_rng(0)
    X, U = _random_state(rng, 8)
    prob = PaperProblem(PaperParams(inertia=(50.0, 40.0, 30.0)))  # non-isotropic: gyro term
    assert check_jacobians(prob, X, U).rel_err < 1e-7


def test_aoa_gradient_and_frames():
    rng = np.random.default_rng(1)
    X, _ = _random_state(rng, 5)
    prob = PaperProblem()
    Gq, Gv = prob.aoa_gradients(X)
    e = 1e-6
    for j in range(13):
        d = np.zeros(13)
        d[j] = e
        fd = (prob.aoa_value(X + d) - prob.aoa_value(X - d)) / (2 * e)
        an = Gq[:, j - 6] if 6 <= j < 10 else (Gv[:, j - 3] if 3 <= j < 6 else 0.0)
        assert np.allclose(fd, an, atol=1e-6)
    # v0 at q = identity (nose East): alpha = atan(8 / 9) = 41.6 deg < 45 deg.
    x0 = PaperParams().x0[None, :]
    assert prob.aoa_value(x0)[0] == pytest.approx(8.0 - 9.0)
    assert np.allclose(dcm_GB(np.array([[1.0, 0, 0, 0]]))[0], np.eye(3))
    # Identity in G (East-South-Down) is heading East in the project's NED convention.
    assert np.allclose(q_G_to_NED(np.array([[1.0, 0, 0, 0]]))[0], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])


def test_printed_moment_bounds_are_infeasible():
    p = PaperParams(M_min=PRINTED_M_MIN)
    arg = moment_bound_infeasibility(p, K=70)
    assert arg.infeasible
    assert arg.min_rate_change == pytest.approx(76 / 69 * 7 * 251.7137 / 50)  # ~39 rad/s
    assert arg.min_rate_change > 70 * arg.allowed_rate_change
    # Clarabel agrees for the Euler/ZOH step with the lower bound linearised along any
    # directions (three random seeds), and is feasible once the lower bound is dropped.
    for seed in range(3):
        assert moment_bound_subproblem_status(p, K=70, seed=seed) == "infeasible"
    assert moment_bound_subproblem_status(replace(p, M_min=0.0), K=70) == "optimal"
    # Inside SCvx the virtual control absorbs the contradiction: never a plan with nu ~ 0.
    res = SCvxSolver(PaperProblem(p), SCvxSettings(K=K_FAST, hold="zoh", max_iterations=3)).solve()
    assert res.status is not SolveStatus.CONVERGED
    assert all(r.solver_status != "optimal" or r.virtual_control_norm > 1.0 for r in res.iterations)


def test_feasible_variant_converges_and_meets_error_bars_small_K():
    sol = solve_case(PaperParams(aoa=False), SCvxSettings(K=K_FAST, max_iterations=10))
    assert sol.final_position_error_m <= 0.1
    assert sol.final_velocity_error_mps <= 0.05
    assert sol.max_constraint_violation <= 1e-6
    assert sol.result.iterations[-1].virtual_control_norm <= 1e-9
    # With the O(1)-per-node cost and the rescaled virtual control (docs/guidance.md) Table 3's
    # settings converge: 4 iterations measured at K = 15.
    assert sol.result.status is SolveStatus.CONVERGED
    assert len(sol.result.iterations) <= 6


def test_with_aoa_plan_is_dynamically_feasible_small_K():
    # Not asserted: convergence. With the AoA bound the attitude is nearly free and the step test
    # is not reached in 10 iterations (docs/guidance.md, "Results").
    sol = solve_case(PaperParams(), SCvxSettings(K=K_FAST))
    assert sol.result.status is not SolveStatus.FAILED
    assert sol.final_position_error_m <= 0.1 and sol.final_velocity_error_mps <= 0.05
    assert sol.max_constraint_violation <= 1e-6  # 1.9e-10 measured (the AoA bound included)


def test_discretization_keeps_the_quaternion_norm_as_the_exact_flow_does():
    # One interval of K = 5 over 76 s with a fast rotation: raw RK4 (2 substeps) drifts off |q|.
    prob = PaperProblem()
    rng = np.random.default_rng(3)
    X, U = _random_state(rng, 5)
    X[:, 10:13] = 0.2 * rng.normal(size=(5, 3))  # ~0.2 rad/s, ~4 rad over a 19 s interval
    U[:, 3:6] = rng.normal(size=(5, 3))  # ~1 N m
    X[2, 6:10] *= 1.1  # a reference off the unit sphere: the propagated norm follows q_k's own
    kw = dict(hold="foh", free_final_time=False, substeps=2)
    raw = discretize(prob.dynamics, prob.jacobians, X, U, 76.0, **kw)
    d = prob.discretize(X, U, 76.0, **kw)
    qn = np.linalg.norm(d.x_prop[:, 6:10], axis=1)
    assert np.allclose(qn, np.linalg.norm(X[:-1, 6:10], axis=1), rtol=1e-12)
    assert np.max(np.abs(np.linalg.norm(raw.x_prop[:, 6:10], axis=1) - qn)) > 1e-3  # RK4 alone drifts
    # same attitude (direction of q), same everything else, and the model still reproduces x_prop
    q_raw = raw.x_prop[:, 6:10] / np.linalg.norm(raw.x_prop[:, 6:10], axis=1, keepdims=True)
    assert np.allclose(d.x_prop[:, 6:10] / qn[:, None], q_raw, atol=1e-14)
    assert np.array_equal(np.delete(d.x_prop, np.s_[6:10], axis=1), np.delete(raw.x_prop, np.s_[6:10], axis=1))
    model = (
        np.einsum("kij,kj->ki", d.A, X[:-1])
        + np.einsum("kij,kj->ki", d.Bm, U[:-1])
        + np.einsum("kij,kj->ki", d.Bp, U[1:])
        + d.w
    )
    assert np.allclose(model, d.x_prop, atol=1e-10)


def test_sensitivity_cases_are_the_papers_13():
    cases = sensitivity_cases(PaperParams())
    assert len(cases) == 13
    assert sum(1 for r, v, _ in cases if r != 1.0) == 6 and sum(1 for r, v, _ in cases if v != 1.0) == 6
    assert cases[1][2].r0 == pytest.approx((7.2, -5.6, 146.4))


def test_params_validation():
    with pytest.raises(ValueError, match="F_min"):
        PaperParams(F_min=2000.0)
    with pytest.raises(ValueError, match="mass"):
        PaperParams(mass=-1.0)


def test_cli_end_to_end(tmp_path):
    out = tmp_path / "run"
    rc = main(["--out", str(out), "--K", str(K_FAST), "--no-sensitivity"])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == (0 if summary["all_cases_converged"] else 1)
    rule = summary["stopping_rule"]
    assert rule["name"] == "feasibility_cost" and rule["position_m"] == 1e-3 and rule["cost_rtol"] == 1e-4
    d = summary["last_defect"]
    # converged means the rule: the recorded last iterate meets every one of its tolerances
    meets = (
        summary["virtual_control_norm"] <= rule["nu_tol"]
        and all(d[k] <= rule[k] for k in ("position_m", "velocity_mps", "quaternion", "rate_rad_s"))
        and summary["last_cost_change"] <= rule["cost_rtol"]
    )
    assert summary["converged"] == meets
    for key in (
        "converged",
        "step_test_passed",
        "last_step",
        "last_cost_change",
        "iterations",
        "virtual_control_norm",
        "final_position_error_m",
        "final_velocity_error_mps",
        "max_constraint_violation",
        "solve_time_s",
        "sensitivity",
    ):
        assert key in summary
    z = np.load(out / "solution.npz")
    assert z["t"].shape == (K_FAST,) and z["r_I"].shape == (K_FAST, 3)
    assert z["q"].shape == (K_FAST, 4) and z["F_I"].shape == (K_FAST, 3)
    assert (out / "fig09_quaternion.png").exists() and (out / "scvx_convergence.png").exists()
    args = ["--K", str(K_FAST), "--no-sensitivity", "--no-plots", "--max-iterations", "2", "--stopping", "step"]
    assert main(["--out", str(tmp_path / "cap"), *args]) == 1  # 2 iterations: not converged
    capped = json.loads((tmp_path / "cap" / "summary.json").read_text())
    assert capped["iterations"] == 2 and capped["settings"]["max_iterations"] == 2
    assert capped["stopping_rule"]["name"] == "step" and not capped["converged"]
    with pytest.raises(ValueError, match="max_iterations"):
        main(["--out", str(tmp_path / "bad"), "--K", str(K_FAST), "--no-sensitivity", "--max-iterations", "0"])


@pytest.mark.slow
def test_full_K_nominal_and_13_cases(tmp_path):
    assert main(["--out", str(tmp_path), "--no-plots"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["sensitivity"]) == 13
    for e in summary["sensitivity"]:
        assert e["final_position_error_m"] <= 0.1 and e["final_velocity_error_mps"] <= 0.05
        assert e["max_constraint_violation"] <= 1e-3, e
        assert e["converged"], e  # by PaperStoppingRule (docs/guidance.md, "Stopping rule")
    assert summary["all_cases_converged"]


def test_stopping_rule_tolerances_and_validation():
    rule = PaperStoppingRule()
    tol = rule.defect_tolerance()
    assert tol.shape == (13,) and tol[0] == 1e-3 and tol[3] == 1e-5 and tol[6] == 5e-4 and tol[10] == 1e-4
    st = rule.settings(SCvxSettings(K=K_FAST))
    assert st.stopping == "feasibility_cost" and st.cost_rtol == rule.cost_rtol
    with pytest.raises(ValueError, match="position_m"):
        PaperStoppingRule(position_m=0.0)
    with pytest.raises(ValueError, match="stopping"):
        SCvxSettings(stopping="never")


def test_stopping_rule_stops_where_the_rule_holds_and_not_before():
    """The engine stops at the first accepted iterate meeting the rule; every earlier one misses it."""
    rule = PaperStoppingRule()
    res = SCvxSolver(PaperProblem(PaperParams(), rule), rule.settings(SCvxSettings(K=20, max_iterations=15))).solve()
    recs = res.iterations
    ok = [
        r.virtual_control_norm <= rule.nu_tol and r.defect_ratio <= 1 and r.cost_change <= rule.cost_rtol for r in recs
    ]
    if res.converged:
        assert ok[-1] and not any(ok[:-1])
    else:
        assert not any(ok)
