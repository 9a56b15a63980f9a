"""Successive convexification (SCvx) engine, independent of any particular problem.

A problem plugs in through the :class:`SCvxProblem` protocol: it supplies the nonlinear dynamics
and their Jacobians (vectorised over nodes), its convex cost and constraints as cvxpy expressions
over the physical state/control trajectories, numerical data those constraints need from the
reference trajectory (e.g. linearisation directions of nonconvex constraints), an affine scaling
and an initial guess. The engine owns discretization, scaling, virtual control, trust region,
the convergence test and the bookkeeping. See docs/guidance.md for the formulation. Settings,
records and the protocol live in ``guidance.scvx_types`` and are re-exported here.

Subproblem (scaled variables xh (K, n), uh (K, m), sh, nu (K-1, n)):

    min  cost(x, u, sigma) + w_v ||nu||_1 + w_Delta (||xh - xh_ref||^2 + ||uh - uh_ref||^2
                                                     + (sh - sh_ref)^2)          [penalised TR]
    s.t. xh_{k+1} = Ah_k xh_k + Bmh_k uh_k + Bph_k uh_{k+1} + Sh_k sh + wh_k + nu_k
         problem constraints(x, u, sigma),   x = xh S_x + c_x, u = uh S_u + c_u, sigma = s_s sh + c_s
         ||(xh_k - xh_ref_k, uh_k - uh_ref_k)||_2 <= eta, |sh - sh_ref| <= eta   [adaptive TR]
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from typing import Any

import cvxpy as cp
import numpy as np

from guidance.discretize import Discretization, discretize
from guidance.scvx_direct import DirectClarabel
from guidance.scvx_formulation import SubproblemFormulation
from guidance.scvx_state import Candidate as _Candidate
from guidance.scvx_state import Iterate as _Iterate
from guidance.scvx_state import Run as _Run
from guidance.scvx_state import Subproblem as _Subproblem
from guidance.scvx_types import (
    BUILDS,
    INTERFACES,
    SOLVER_REFINEMENTS,
    STOPPING_RULES,
    TRUST_REGIONS,
    IterationRecord,
    JacobianCheck,
    Scaling,
    SCvxError,
    SCvxProblem,
    SCvxResult,
    SCvxSettings,
    SolveStatus,
    check_jacobians,
)

__all__ = [
    "BUILDS",
    "INTERFACES",
    "SOLVER_REFINEMENTS",
    "STOPPING_RULES",
    "TRUST_REGIONS",
    "IterationRecord",
    "JacobianCheck",
    "Scaling",
    "SCvxError",
    "SCvxProblem",
    "SCvxResult",
    "SCvxSettings",
    "SCvxSolver",
    "SolveStatus",
    "check_jacobians",
]

logger = logging.getLogger(__name__)

_OK_STATUSES = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


class SCvxSolver(SubproblemFormulation):
    """SCvx on a problem object. ``solve()`` may be called repeatedly (re-planning); in the
    parametric build the cvxpy problem is compiled once, on the first call."""

    def __init__(self, problem: SCvxProblem, settings: SCvxSettings | None = None) -> None:
        self.problem = problem
        self.settings = settings if settings is not None else SCvxSettings()
        sc = problem.scaling()
        self._sx = np.asarray(sc.x_scale, dtype=float).reshape(problem.n_x)
        self._cx = np.asarray(sc.x_offset, dtype=float).reshape(problem.n_x)
        self._su = np.asarray(sc.u_scale, dtype=float).reshape(problem.n_u)
        self._cu = np.asarray(sc.u_offset, dtype=float).reshape(problem.n_u)
        self._ss = float(sc.sigma_scale)
        self._cs = float(sc.sigma_offset)
        if np.any(self._sx <= 0) or np.any(self._su <= 0) or self._ss <= 0:
            raise SCvxError("scaling factors must be positive")
        self._subs: dict[tuple, _Subproblem] = {}  # parametric builds, one per formulation variant
        self._fixed_sigma: float | None = None

    def subproblems(self) -> list[_Subproblem]:
        """The parametric builds so far, one per formulation variant (diagnostics and tests)."""
        return list(self._subs.values())

    def formulations(self) -> list[tuple]:
        """The keys of those builds: (K, hold, trust region, w_delta, w_v, the problem's
        ``formulation_key()``)."""
        return list(self._subs)

    # ---- pieces of an iteration ----------------------------------------------------------------
    def _check_guess(self, K, X, U, sigma) -> tuple[np.ndarray, np.ndarray, float]:
        n, m = self.problem.n_x, self.problem.n_u
        X = np.array(X, dtype=float)
        U = np.array(U, dtype=float)
        if X.shape != (K, n) or U.shape != (K, m):
            raise ValueError(
                f"initial guess shapes X{X.shape}, U{U.shape}; expected X({K}, {n}), U({K}, {m}) for K={K}"
            )
        sigma = float(sigma)
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and math.isfinite(sigma) and sigma > 0):
            raise ValueError("initial guess must be finite with sigma > 0")
        return X, U, sigma

    def _discretize(self, st: SCvxSettings, X, U, sigma) -> Discretization:
        kw = dict(hold=st.hold, free_final_time=self.problem.free_final_time, substeps=st.rk4_substeps)
        custom = getattr(self.problem, "discretize", None)
        if custom is not None:  # optional protocol hook: a problem's own (e.g. compiled) scheme
            return custom(X, U, sigma, **kw)
        return discretize(self.problem.dynamics, self.problem.jacobians, X, U, sigma, **kw)

    def _propagated(self, st: SCvxSettings, X, U, sigma) -> Discretization:
        """A candidate's nonlinear propagation (its defects and merit need no more). With the
        optional protocol hook ``propagate_intervals`` the linear model is left out until the
        candidate becomes a reference (``_linearized``): a converged, capped or rejected
        candidate never needs it. Without the hook, the full discretization."""
        hook = getattr(self.problem, "propagate_intervals", None)
        if hook is None:
            return self._discretize(st, X, U, sigma)
        kw = dict(hold=st.hold, free_final_time=self.problem.free_final_time, substeps=st.rk4_substeps)
        return Discretization.propagated(hook(X, U, sigma, **kw))

    def _linearized(self, st: SCvxSettings, ref: _Iterate) -> bool:
        """Give ``ref`` its linear model if it has only its propagation; False if not finite."""
        if ref.d.linearized:
            return True
        d = self._discretize(st, ref.X, ref.U, ref.sigma)
        if not self._finite(d):
            return False
        ref.d = d
        return True

    @staticmethod
    def _finite(d: Discretization) -> bool:
        return all(np.all(np.isfinite(a)) for a in (d.A, d.Bm, d.Bp, d.w, d.x_prop) if a is not None)

    def _defects(self, d: Discretization, X) -> np.ndarray:
        return (d.x_prop - X[1:]) / self._sx[None, :]

    def _defect_ratio(self, st: SCvxSettings, d: Discretization, X) -> float:
        """max_i max_k |defect_k,i| / tol_i (the feasibility half of the "feasibility_cost" rule)."""
        tol_fn = getattr(self.problem, "defect_tolerance", None)
        if tol_fn is None:
            return float(np.max(np.abs(self._defects(d, X)))) / st.defect_tol
        tol = np.asarray(tol_fn(), dtype=float).reshape(self.problem.n_x)
        return float(np.max(np.max(np.abs(d.x_prop - X[1:]), axis=0) / tol))

    def _cost_of(self, X, U, sigma, data) -> float:
        fast = getattr(self.problem, "cost_value", None)
        if fast is not None:
            return float(fast(X, U, sigma, data))
        c = self.problem.cost(X, U, sigma, data)
        return float(c.value) if hasattr(c, "value") else float(c)

    def _merit(self, st: SCvxSettings, X, U, sigma, d: Discretization, data) -> float:
        """Nonlinear merit: problem cost + w_v * ||defects||_1 (for the ratio test)."""
        return self._cost_of(X, U, sigma, data) + st.w_v * float(np.sum(np.abs(self._defects(d, X))))

    def _subproblem(self, run: _Run, ref: _Iterate, data_vals) -> tuple[_Subproblem, dict]:
        """The subproblem about ``ref``, built or refilled; returns it and the scaled reference."""
        st, pr = run.settings, self.problem
        Xh, Uh, shv = self._to_hat(ref.X, ref.U, ref.sigma)
        model_vals = self._scaled_model(ref.d)
        ref_vals: dict[str, Any] = {"xh": Xh, "uh": Uh}
        if pr.free_final_time:
            ref_vals["sh"] = np.asarray(shv)
        if st.trust_region == "adaptive":
            ref_vals["eta"] = np.asarray(run.eta)
        if st.build != "parametric":
            return self._formulate(st, model_vals, ref_vals, data_vals, run.sigma_fixed), ref_vals
        # one build per formulation: a problem whose cost or constraints come in variants names
        # the current one with the optional ``formulation_key()`` hook
        variant = getattr(pr, "formulation_key", None)
        key = (st.K, st.hold, st.trust_region, st.w_delta, st.w_v, variant() if variant else None)
        sub = self._subs.get(key)
        if sub is None:
            tb = time.perf_counter()
            sub = self._subs[key] = self._build_parametric(st, model_vals, ref_vals, data_vals, run.sigma_fixed)
            self._fixed_sigma = run.sigma_fixed
            run.build_time = time.perf_counter() - tb
        if st.interface != "clarabel":
            self._fill(sub, model_vals, ref_vals, data_vals)
        elif sub.direct is None or not sub.direct.own_refill or getattr(pr, "cost_value", None) is None:
            # the parameters hold the values: the build (cvxpy's data), get_problem_data, or a
            # candidate's cost from the cvxpy expression
            self._fill(sub, model_vals, ref_vals, data_vals)
            if sub.direct is None:
                sub.direct = DirectClarabel(sub.problem, sub.variables())
            sub.direct.refill()
        else:  # the numbers straight into the program; the cvxpy parameters are not read
            named = ((sub.params, model_vals), (sub.params, ref_vals), (sub.data_params, data_vals))
            sub.direct.refill({params[k].id: v for params, vals in named for k, v in vals.items()})
        return sub, ref_vals

    @staticmethod
    def _clarabel_once(st: SCvxSettings, sub: _Subproblem, refine: bool, fresh: bool) -> tuple[str, float, Any]:
        """(cvxpy status, Clarabel's solve time, the variables' values by name or None). ``fresh``:
        the direct interface sets its solver up anew (the first subproblem of a solve) rather than
        updating the last one's data."""
        if st.interface == "clarabel":
            return sub.direct.solve(st.solver_tol, st.solver_max_iter, refine, fresh)
        opts = dict(
            tol_gap_abs=st.solver_tol,
            tol_gap_rel=st.solver_tol,
            tol_feas=st.solver_tol,
            max_iter=st.solver_max_iter,
            iterative_refinement_enable=refine,
        )
        try:
            # warm_start=False: cvxpy's default (True) hands Clarabel the previous solve's solver to
            # update in place, which makes a solve depend on the solves before it (an expert's episode
            # on the episodes flown before it); a fresh solver per solve is reproducible
            with warnings.catch_warnings():
                if not refine:  # an inaccurate solve without refinement is solved again with it (_run_clarabel)
                    warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                sub.problem.solve(solver=cp.CLARABEL, warm_start=False, **opts)
            status = str(sub.problem.status)
        except cp.SolverError as exc:
            status = f"solver_error: {exc}"
        stime = sub.problem.solver_stats.solve_time if sub.problem.solver_stats else None
        values = None
        if status in _OK_STATUSES and sub.xh.value is not None:
            values = {name: v.value for name, v in sub.variables().items()}
        return status, float(stime) if stime is not None else 0.0, values

    def _run_clarabel(self, st: SCvxSettings, sub: _Subproblem, fresh: bool) -> tuple[str, float, bool, Any]:
        """(cvxpy status, Clarabel's solve time, retried, values): see ``SOLVER_REFINEMENTS``."""
        if st.solver_refinement == "on":
            status, stime, values = self._clarabel_once(st, sub, True, fresh)
            return status, stime, False, values
        status, stime, values = self._clarabel_once(st, sub, False, fresh)
        if status == cp.OPTIMAL and values is not None:
            return status, stime, False, values
        logger.info("SCvx: subproblem %s without iterative refinement; solved again with it", status)
        status, again, values = self._clarabel_once(st, sub, True, False)
        return status, stime + again, True, values

    def _candidate(self, st: SCvxSettings, sub: _Subproblem, values, ref_vals, sigma_ref: float, data) -> _Candidate:
        xh, uh, sh = values["xh"], values["uh"], values.get("sh")
        Xn = xh * self._sx + self._cx
        Un = uh * self._su + self._cu
        sn = float(sh) * self._ss + self._cs if sh is not None else sigma_ref
        dz = np.hstack([xh - ref_vals["xh"], uh - ref_vals["uh"]])
        step = float(np.max(np.linalg.norm(dz, axis=1)))
        if sh is not None:
            step = max(step, abs(float(sh) - float(ref_vals["sh"])))
        nu_norm = float(np.sum(np.abs(values["nu"]))) / st.w_v
        # the cost of the solution: the problem's numpy hook where it has one (the same function
        # as the cvxpy expression, without walking the expression tree), else cvxpy's value
        fast = getattr(self.problem, "cost_value", None)
        if fast is not None:
            return _Candidate(Xn, Un, sn, nu_norm, step, float(fast(Xn, Un, sn, data)))
        if st.interface == "clarabel":  # the expression's value needs the variables' values
            for name, var in sub.variables().items():
                var.value = values[name]
        return _Candidate(Xn, Un, sn, nu_norm, step, float(sub.cost.value))

    def _damped(self, run: _Run, ref: _Iterate, cand: _Candidate, data) -> tuple | None:
        """A step whose end the dynamics cannot propagate (non-finite, e.g. a quaternion far from
        unit norm) is not a failure of the problem but of the trust region: the adaptive variant
        rejects it (its radius shrinks: a candidate with an infinite merit), the penalised one backs
        off along it, halving up to six times, to the first point that propagates. The damped
        iterate is no subproblem solution, so its ||nu||_1 is recorded as NaN and it cannot be the
        converged one. None: nothing propagates."""
        st = run.settings
        for alpha in 0.5 ** np.arange(1, 7):
            if st.trust_region == "adaptive":
                break
            X = ref.X + alpha * (cand.X - ref.X)
            U = ref.U + alpha * (cand.U - ref.U)
            sigma = ref.sigma + alpha * (cand.sigma - ref.sigma)
            dn = self._propagated(st, X, U, sigma)
            if self._finite(dn):
                return _Candidate(X, U, sigma, math.nan, alpha * cand.step, self._cost_of(X, U, sigma, data)), dn
        if st.trust_region == "adaptive" and run.eta > st.eta_min:
            run.eta = max(run.eta / st.shrink, st.eta_min)
            return _Candidate(ref.X, ref.U, ref.sigma, math.nan, 0.0, ref.cost), ref.d
        return None

    def _ratio_test(self, run: _Run, ref: _Iterate, cand: _Candidate, dn: Discretization, data) -> tuple:
        """Adaptive trust region: (accepted, ratio) and the radius updated in ``run``."""
        st = run.settings
        j_ref = self._merit(st, ref.X, ref.U, ref.sigma, ref.d, data)
        j_new = self._merit(st, cand.X, cand.U, cand.sigma, dn, data)
        pred = j_ref - (cand.cost + st.w_v * cand.nu_norm)
        ratio = 1.0 if abs(pred) < 1e-12 * max(1.0, abs(j_ref)) else (j_ref - j_new) / pred
        accepted = True
        if ratio < st.rho0:
            accepted = False
            run.eta = max(run.eta / st.shrink, st.eta_min)
        elif ratio < st.rho1:
            run.eta = max(run.eta / st.shrink, st.eta_min)
        elif ratio >= st.rho2:
            run.eta = min(run.eta * st.grow, st.eta_max)
        return accepted, ratio

    def _fail(self, run: _Run, it: int, message: str, cost, nu, step, tr, status, stime, t_it, retried) -> None:
        run.message = message
        logger.error("SCvx: %s", message)
        nan = math.nan
        run.records.append(
            IterationRecord(
                it, cost, nan, nu, step, tr, False, status, stime, time.perf_counter() - t_it, solver_retried=retried
            )
        )
        run.status = SolveStatus.FAILED

    @staticmethod
    def _converged(st: SCvxSettings, cand: _Candidate, rec: IterationRecord) -> bool:
        if st.stopping == "step":
            return cand.nu_norm <= st.nu_tol and cand.step <= st.delta_tol
        return cand.nu_norm <= st.nu_tol and rec.defect_ratio <= 1.0 and rec.cost_change <= st.cost_rtol

    def _iterate(self, run: _Run, it: int, ref: _Iterate) -> _Iterate | None:
        """One SCvx iteration about ``ref``; returns the new reference, or None when the solve stops."""
        st, pr = run.settings, self.problem
        t_it = time.perf_counter()
        tr_value = run.eta if st.trust_region == "adaptive" else st.w_delta
        nan = math.nan
        if not self._linearized(st, ref):
            msg = f"non-finite linearization about the reference of iteration {it}"
            self._fail(run, it, msg, nan, nan, nan, tr_value, "not solved", 0.0, t_it, False)
            return None
        data_vals = {k: np.asarray(v, dtype=float) for k, v in pr.reference_data(ref.X, ref.U, ref.sigma).items()}
        sub, ref_vals = self._subproblem(run, ref, data_vals)
        cvx_status, stime, retried, values = self._run_clarabel(st, sub, fresh=it == 1)
        run.solver_total += stime
        if cvx_status not in _OK_STATUSES or values is None:
            msg = f"subproblem of iteration {it} failed: cvxpy status {cvx_status!r} (trust region {tr_value:g})"
            self._fail(run, it, msg, nan, nan, nan, tr_value, cvx_status, stime, t_it, retried)
            return None
        if cvx_status == cp.OPTIMAL_INACCURATE:
            logger.warning("SCvx: iteration %d subproblem solved inaccurately", it)
        cand = self._candidate(st, sub, values, ref_vals, ref.sigma, data_vals)
        dn = self._propagated(st, cand.X, cand.U, cand.sigma)
        rejected = False
        if not self._finite(dn):
            damped = self._damped(run, ref, cand, data_vals)
            if damped is None:
                msg = f"non-finite discretization of the iteration-{it} solution"
                self._fail(run, it, msg, cand.cost, cand.nu_norm, cand.step, tr_value, cvx_status, stime, t_it, retried)
                return None
            cand, dn = damped
            rejected = st.trust_region == "adaptive"
            logger.info("SCvx: iteration %d step left the dynamics' domain; damped to %.3g", it, cand.step)
        ratio, accepted = None, not rejected
        if st.trust_region == "adaptive" and not rejected:
            accepted, ratio = self._ratio_test(run, ref, cand, dn, data_vals)
        change = abs(cand.cost - ref.cost) / max(abs(ref.cost), 1e-12) if math.isfinite(ref.cost) else nan
        rec = IterationRecord(
            it,
            cand.cost,
            float(np.max(np.abs(self._defects(dn, cand.X)))),
            cand.nu_norm,
            cand.step,
            tr_value,
            accepted,
            cvx_status,
            stime,
            time.perf_counter() - t_it,
            ratio,
            change,
            self._defect_ratio(st, dn, cand.X),
            retried,
        )
        run.records.append(rec)
        logger.debug(
            "SCvx it %d: cost %.6g defect %.3g |nu| %.3g step %.3g tr %.3g acc %s",
            it,
            cand.cost,
            rec.defect,
            cand.nu_norm,
            cand.step,
            tr_value,
            accepted,
        )
        if not accepted:
            return ref
        new = _Iterate(cand.X, cand.U, cand.sigma, dn, cand.cost)
        if self._converged(st, cand, rec):
            run.status = SolveStatus.CONVERGED
        return new

    def _not_converged_message(self, run: _Run) -> str:
        st, last = run.settings, run.records[-1]
        if st.stopping == "step":
            return (
                f"not converged after {st.max_iterations} iterations: |nu| "
                f"{last.virtual_control_norm:.3g} (tol {st.nu_tol:g}), step "
                f"{last.step_size:.3g} (tol {st.delta_tol:g})"
            )
        return (
            f"not converged after {st.max_iterations} iterations: |nu| {last.virtual_control_norm:.3g} "
            f"(tol {st.nu_tol:g}), defect/tolerance {last.defect_ratio:.3g} (tol 1), relative cost "
            f"change {last.cost_change:.3g} (tol {st.cost_rtol:g})"
        )

    # ---- main loop -----------------------------------------------------------------------------
    def solve(
        self,
        initial_guess: tuple[np.ndarray, np.ndarray, float] | None = None,
        settings: SCvxSettings | None = None,
    ) -> SCvxResult:
        """Run SCvx from ``initial_guess`` (X, U, sigma), default ``problem.initial_guess(K)``.

        Pass the previous plan to warm-start a re-plan. ``settings`` replaces the solver's own
        settings for this solve only (e.g. a re-plan's iteration cap and trust region).
        """
        st = settings if settings is not None else self.settings
        t_start = time.perf_counter()
        if initial_guess is None:
            initial_guess = self.problem.initial_guess(st.K)
        X, U, sigma = self._check_guess(st.K, *initial_guess)
        d = self._discretize(st, X, U, sigma)
        if not self._finite(d):
            raise SCvxError("non-finite discretization at the initial guess (dynamics or Jacobians returned NaN/inf)")
        run = _Run(settings=st, sigma_fixed=sigma, eta=st.eta0)
        if self._subs and not self.problem.free_final_time and self._fixed_sigma not in (None, sigma):
            self._subs.clear()  # fixed final time is baked into the build; rebuild for a new one
        ref = _Iterate(X, U, sigma, d)
        for it in range(1, st.max_iterations + 1):
            new = self._iterate(run, it, ref)
            if new is None:
                break
            ref = new
            if run.status is SolveStatus.CONVERGED:
                break
        if run.status is SolveStatus.MAX_ITERATIONS:
            run.message = self._not_converged_message(run)
            # The result's status carries it; callers that cap iterations on purpose (the expert's
            # warm re-plans) would otherwise flood the log.
            logger.info("SCvx: %s", run.message)
        wall = time.perf_counter() - t_start
        logger.info(
            "SCvx: %s in %d iterations, %.3f s wall, %.3f s solver",
            run.status.value,
            len(run.records),
            wall,
            run.solver_total,
        )
        return SCvxResult(
            status=run.status,
            X=ref.X,
            U=ref.U,
            sigma=float(ref.sigma),
            iterations=tuple(run.records),
            wall_time_s=wall,
            solver_time_s=run.solver_total,
            message=run.message,
            first_build_time_s=run.build_time,
        )
