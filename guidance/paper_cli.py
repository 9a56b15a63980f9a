"""The command line of the paper's problem: ``python -m guidance.paper --out DIR``.

Solves the nominal case and the 13 sensitivity cases with Table 3's settings, stops each by
:class:`guidance.paper.PaperStoppingRule` (or, with ``--stopping step``, by Table 3's step test),
and writes ``summary.json``, ``solution.npz``, ``sensitivity.npz`` and the figures. Exits 0 when
every case converged by the rule.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from guidance.paper import (
    PRINTED_M_MIN,
    PaperParams,
    PaperProblem,
    PaperSolution,
    PaperStoppingRule,
    moment_bound_infeasibility,
    q_G_to_NED,
    sensitivity_cases,
    solve_case,
)
from guidance.scvx import SCvxSettings

STOPPINGS = ("feasibility_cost", "step")


def _case_summary(sol: PaperSolution, rule: PaperStoppingRule, settings: SCvxSettings) -> dict[str, Any]:
    """One case's figures; ``converged`` is the run's stopping rule, ``step_test_passed`` Table 3's
    step test (||nu||_1 <= nu_tol and step <= delta_tol) on the last iterate, reported either way."""
    res = sol.result
    last = res.iterations[-1]
    problem = PaperProblem(sol.params, rule)
    return {
        "converged": res.converged,
        "step_test_passed": bool(last.virtual_control_norm <= settings.nu_tol and last.step_size <= settings.delta_tol),
        "last_step": last.step_size,
        "last_defect": rule.defects(problem, res.X, res.U, settings),
        "last_defect_ratio": last.defect_ratio,
        "last_cost_change": last.cost_change,
        "status": res.status.value,
        "message": res.message,
        "iterations": len(res.iterations),
        "virtual_control_norm": last.virtual_control_norm,
        "step_size": last.step_size,
        "final_position_error_m": sol.final_position_error_m,
        "final_velocity_error_mps": sol.final_velocity_error_mps,
        "max_constraint_violation": sol.max_constraint_violation,
        "solve_time_s": res.wall_time_s,
        "solver_time_s": res.solver_time_s,
        "cost": last.cost,
    }


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PaperRunConfig:
    """What ``python -m guidance.paper`` runs. out: output directory; K: nodes; sensitivity:
    solve the 13 cases; printed_moment_bound: use the paper's M_min (infeasible) instead of the
    variant M_min = 0; trust_region / hold / build: engine options; max_iterations: i_max
    (Table 3: 10, a cap); stopping: "feasibility_cost" (``PaperStoppingRule``, default) or "step"
    (Table 3's step test)."""

    out: str
    K: int = 70
    max_iterations: int = 10
    sensitivity: bool = True
    printed_moment_bound: bool = False
    trust_region: str = "penalized"
    hold: str = "foh"
    build: str = "rebuild"
    plots: bool = True
    stopping: str = "feasibility_cost"

    def __post_init__(self) -> None:
        if self.stopping not in STOPPINGS:
            raise ValueError(f"PaperRunConfig.stopping = {self.stopping!r}; allowed: {STOPPINGS}")


def run(config: PaperRunConfig, progress=None) -> dict[str, Any]:
    """Solve the nominal case (and the sensitivity cases), write outputs, return the summary.

    ``progress``: optional callable taking one line of text (the CLI prints it)."""
    say = progress if progress is not None else (lambda s: None)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = SCvxSettings(
        K=config.K,
        trust_region=config.trust_region,
        hold=config.hold,
        build=config.build,
        max_iterations=config.max_iterations,
    )
    rule = PaperStoppingRule()
    if config.stopping == "feasibility_cost":
        settings = rule.settings(settings)
    base = PaperParams(M_min=PRINTED_M_MIN if config.printed_moment_bound else 0.0)
    arg = moment_bound_infeasibility(replace(base, M_min=PRINTED_M_MIN), config.K)
    cases = sensitivity_cases(base) if config.sensitivity else [(1.0, 1.0, base)]
    sols: list[PaperSolution] = []
    entries = []
    t0 = time.perf_counter()
    for rs, vs, params in cases:
        sol = solve_case(params, settings, rule=rule)
        sols.append(sol)
        e = {"r0_scale": rs, "v0_scale": vs, **_case_summary(sol, rule, settings)}
        entries.append(e)
        say(
            f"case r0x{rs:<4g} v0x{vs:<4g}: {e['status']:<14} it={e['iterations']:2d} step={e['last_step']:.3f} "
            f"|r_f|={e['final_position_error_m']:.2e} m |v_f|={e['final_velocity_error_mps']:.2e}"
            f" m/s viol={e['max_constraint_violation']:.1e} t={e['solve_time_s']:.2f}s"
        )
    nominal = sols[0]
    summary = {
        **_case_summary(nominal, rule, settings),
        "stopping_rule": _rule_record(config, rule, settings),
        "constraint_violations": nominal.violations,
        "sensitivity": entries if config.sensitivity else [],
        "all_cases_converged": all(e["converged"] for e in entries),
        "total_time_s": time.perf_counter() - t0,
        "printed_moment_bound_argument": {
            "M_min_printed_Nm": PRINTED_M_MIN,
            "dt_s": arg.dt,
            "min_rate_change_rad_s": arg.min_rate_change,
            "allowed_rate_change_rad_s": arg.allowed_rate_change,
            "infeasible": arg.infeasible,
        },
        "config": asdict(config),
        "params": asdict(base),
        "settings": asdict(settings),
        "iterations_history": [asdict(r) for r in nominal.result.iterations],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    _save_solution(out / "solution.npz", nominal)
    if config.sensitivity:
        np.savez(
            out / "sensitivity.npz",
            r0_scale=np.array([c[0] for c in cases]),
            v0_scale=np.array([c[1] for c in cases]),
            t=np.stack([s.t for s in sols]),
            r_I=np.stack([s.result.X[:, 0:3] for s in sols]),
            v_I=np.stack([s.result.X[:, 3:6] for s in sols]),
        )
    if config.plots:
        from guidance import paper_plots

        paper_plots.plot_all(out)
    return summary


def _rule_record(config: PaperRunConfig, rule: PaperStoppingRule, settings: SCvxSettings) -> dict[str, Any]:
    if config.stopping == "step":
        return {
            "name": "step",
            "test": "||nu||_1 <= nu_tol and max_k ||dz_k||_2 <= delta_tol (scaled units)",
            "nu_tol": settings.nu_tol,
            "delta_tol": settings.delta_tol,
            "max_iterations": settings.max_iterations,
        }
    return {
        "name": "feasibility_cost",
        "test": (
            "||nu||_1 <= nu_tol and every interval's nonlinear defect within its group's tolerance "
            "and |J_i - J_i-1| / |J_i-1| <= cost_rtol"
        ),
        **asdict(rule),
        "max_iterations": settings.max_iterations,
    }


def _save_solution(path: Path, sol: PaperSolution) -> None:
    X, U = sol.result.X, sol.result.U
    it = sol.result.iterations
    np.savez(
        path,
        t=sol.t,
        r_I=X[:, 0:3],
        v_I=X[:, 3:6],
        q=X[:, 6:10],
        q_NB=q_G_to_NED(X[:, 6:10]),
        omega_B=X[:, 10:13],
        F_I=U[:, 0:3],
        M_B=U[:, 3:6],
        r_I_prop=sol.X_prop[:, 0:3],
        v_I_prop=sol.X_prop[:, 3:6],
        history_virtual_control=np.array([r.virtual_control_norm for r in it]),
        history_step=np.array([r.step_size for r in it]),
        history_defect=np.array([r.defect for r in it]),
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m guidance.paper", description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--K", type=int, default=70, help="temporal nodes (paper: 70)")
    ap.add_argument("--max-iterations", type=int, default=10, help="SCvx iteration cap i_max (Table 3: 10)")
    ap.add_argument("--no-sensitivity", action="store_true", help="solve the nominal case only")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument(
        "--printed-moment-bound",
        action="store_true",
        help="use the paper's M_min = 7 F_min (infeasible) instead of M_min = 0",
    )
    ap.add_argument("--trust-region", choices=("penalized", "adaptive"), default="penalized")
    ap.add_argument("--hold", choices=("foh", "zoh"), default="foh")
    ap.add_argument("--build", choices=("parametric", "rebuild"), default="rebuild")
    ap.add_argument(
        "--stopping",
        choices=STOPPINGS,
        default="feasibility_cost",
        help="convergence test: the stopping rule of guidance.paper.PaperStoppingRule, or Table 3's step test",
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="log SCvx iterations")
    a = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if a.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    cfg = PaperRunConfig(
        out=a.out,
        K=a.K,
        sensitivity=not a.no_sensitivity,
        printed_moment_bound=a.printed_moment_bound,
        trust_region=a.trust_region,
        hold=a.hold,
        build=a.build,
        plots=not a.no_plots,
        max_iterations=a.max_iterations,
        stopping=a.stopping,
    )
    summary = run(cfg, progress=lambda s: print(s, flush=True))
    print(
        f"nominal: converged={summary['converged']} iterations={summary['iterations']} "
        f"|r_f|={summary['final_position_error_m']:.3e} m "
        f"|v_f|={summary['final_velocity_error_mps']:.3e} m/s "
        f"max violation={summary['max_constraint_violation']:.2e}; "
        f"all cases converged={summary['all_cases_converged']} ({summary['stopping_rule']['name']}); wrote {a.out}"
    )
    return 0 if summary["all_cases_converged"] else 1


if __name__ == "__main__":
    sys.exit(main())
