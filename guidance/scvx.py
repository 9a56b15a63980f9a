"""Successive convexification (SCvx) engine, independent of any particular problem.

A problem plugs in through the :class:`SCvxProblem` protocol: it supplies the nonlinear dynamics
and their Jacobians (vectorised over nodes), its convex cost and constraints as cvxpy expressions
over the physical state/control trajectories, numerical data those constraints need from the
reference trajectory (e.g. linearisation directions of nonconvex constraints), an affine scaling
and an initial guess. The engine owns discretization, scaling, virtual control, trust region,
the convergence test and the bookkeeping. See docs/guidance.md for the formulation.

Subproblem (scaled variables xh (K, n), uh (K, m), sh, nu (K-1, n)):

    min  cost(x, u, sigma) + w_v ||nu||_1 + w_Delta (||xh - xh_ref||^2 + ||uh - uh_ref||^2
                                                     + (sh - sh_ref)^2)          [penalised TR]
    s.t. xh_{k+1} = Ah_k xh_k + Bmh_k uh_k + Bph_k uh_{k+1} + Sh_k sh + wh_k + nu_k
         problem constraints(x, u, sigma),   x = xh S_x + c_x, u = uh S_u + c_u, sigma = s_s sh + c_s
         ||(xh_k - xh_ref_k, uh_k - uh_ref_k)||_2 <= eta, |sh - sh_ref| <= eta   [adaptive TR]
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import cvxpy as cp
import numpy as np

from guidance.discretize import HOLDS, Discretization, discretize

logger = logging.getLogger(__name__)

TRUST_REGIONS = ("penalized", "adaptive")
BUILDS = ("parametric", "rebuild")


class SCvxError(RuntimeError):
    """Raised where continuing makes no sense: a problem object that breaks the protocol
    (wrong shapes, non-finite dynamics on the initial guess)."""


# --------------------------------------------------------------------------------------------
# Settings, records, results
# --------------------------------------------------------------------------------------------


def _check_range(
    name: str, value: float, lo: float | None = None, hi: float | None = None, lo_open: bool = False
) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value <= hi
    if not ok:
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ValueError(
            f"SCvxSettings.{name}={value!r} is outside the allowed range "
            f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}]"
        )


@dataclass(frozen=True)
class SCvxSettings:
    """SCvx algorithm parameters. Defaults are the paper's Table 3 where it gives them.

    K: number of temporal nodes (Table 3: 70).
    w_v: virtual-control L1 penalty weight (Table 3: 1e5).
    w_delta: trust-region penalty weight on the squared scaled step (Table 3: 1e-3).
    nu_tol: convergence tolerance on ||nu||_1, scaled units (Table 3: 1e-9).
    delta_tol: convergence tolerance on the step max_k ||dz_k||_2, scaled units (Table 3: 1e-3).
    max_iterations: i_max (Table 3: 10).
    hold: "foh" (first-order hold, default) or "zoh".
    trust_region: "penalized" (default, Table 3) or "adaptive" (hard radius, ratio test).
    eta0, eta_min, eta_max: initial / smallest / largest radius of the adaptive trust region.
    rho0, rho1, rho2: ratio-test thresholds (reject below rho0, shrink below rho1, grow above rho2).
    shrink, grow: factors dividing / multiplying the radius.
    rk4_substeps: fixed RK4 steps per interval in the discretization.
    build: "parametric" (build the cvxpy problem once, refill Parameters) or "rebuild".
    solver_tol: Clarabel tol_gap_abs = tol_gap_rel = tol_feas.
    solver_max_iter: Clarabel max_iter.
    """

    K: int = 70
    w_v: float = 1e5
    w_delta: float = 1e-3
    nu_tol: float = 1e-9
    delta_tol: float = 1e-3
    max_iterations: int = 10
    hold: str = "foh"
    trust_region: str = "penalized"
    eta0: float = 1.0
    eta_min: float = 1e-4
    eta_max: float = 100.0
    rho0: float = 0.0
    rho1: float = 0.25
    rho2: float = 0.7
    shrink: float = 2.0
    grow: float = 2.0
    rk4_substeps: int = 8
    build: str = "rebuild"
    solver_tol: float = 1e-8
    solver_max_iter: int = 200

    def __post_init__(self) -> None:
        for name in ("K", "max_iterations", "rk4_substeps", "solver_max_iter"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool):
                raise ValueError(f"SCvxSettings.{name}={v!r} must be an int")
        _check_range("K", self.K, 3)
        _check_range("max_iterations", self.max_iterations, 1, 1000)
        _check_range("rk4_substeps", self.rk4_substeps, 1, 1000)
        _check_range("solver_max_iter", self.solver_max_iter, 1)
        _check_range("w_v", self.w_v, 0.0, lo_open=True)
        _check_range("w_delta", self.w_delta, 0.0)
        _check_range("nu_tol", self.nu_tol, 0.0, lo_open=True)
        _check_range("delta_tol", self.delta_tol, 0.0, lo_open=True)
        _check_range("eta_min", self.eta_min, 0.0, lo_open=True)
        _check_range("eta_max", self.eta_max, self.eta_min)
        _check_range("eta0", self.eta0, self.eta_min, self.eta_max)
        _check_range("rho0", self.rho0, None, 1.0)
        _check_range("rho1", self.rho1, self.rho0, 1.0)
        _check_range("rho2", self.rho2, self.rho1, 1.0)
        _check_range("shrink", self.shrink, 1.0, lo_open=True)
        _check_range("grow", self.grow, 1.0)
        _check_range("solver_tol", self.solver_tol, 0.0, 1e-2, lo_open=True)
        for name, allowed in (("hold", HOLDS), ("trust_region", TRUST_REGIONS), ("build", BUILDS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"SCvxSettings.{name}={getattr(self, name)!r} is not one of {allowed}")


class SolveStatus(str, enum.Enum):
    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    FAILED = "failed"


@dataclass(frozen=True)
class IterationRecord:
    """One SCvx iteration.

    cost: problem cost of the subproblem solution (physical, as the problem defines it).
    defect: max_k ||x_prop_{k+1} - x_{k+1}||_inf of the new solution, scaled units (nonlinear
        propagation over each interval from x_k, versus the next node).
    virtual_control_norm: ||nu||_1, scaled units.
    step_size: max_k ||(dxh_k, duh_k)||_2 (and |dsh|), scaled units.
    trust_region: radius eta (adaptive) or weight w_delta (penalized) used in this iteration.
    accepted: whether the step became the new reference (always, for the penalized variant).
    ratio: actual / predicted merit reduction (adaptive only, else None).
    solver_status: cvxpy status string; solver_time_s: Clarabel's reported solve time;
    wall_time_s: the whole iteration (discretization, refill, solve, bookkeeping).
    """

    iteration: int
    cost: float
    defect: float
    virtual_control_norm: float
    step_size: float
    trust_region: float
    accepted: bool
    solver_status: str
    solver_time_s: float
    wall_time_s: float
    ratio: float | None = None


@dataclass(frozen=True, eq=False)
class SCvxResult:
    """Outcome of :meth:`SCvxSolver.solve`.

    X: (K, n) states, U: (K, m) controls (physical units), sigma: final time t_f [s];
    the last accepted iterate (or the initial guess if none was). ``message`` explains a
    failure with its iteration and solver status.
    """

    status: SolveStatus
    X: np.ndarray
    U: np.ndarray
    sigma: float
    iterations: tuple[IterationRecord, ...]
    wall_time_s: float
    solver_time_s: float
    message: str = ""
    first_build_time_s: float = 0.0

    @property
    def converged(self) -> bool:
        return self.status is SolveStatus.CONVERGED


@dataclass(frozen=True, eq=False)
class Scaling:
    """Diagonal affine scaling x = x_scale * xh + x_offset (per component), same for u and sigma.

    x_scale, x_offset: (n,); u_scale, u_offset: (m,); sigma_scale, sigma_offset: scalars.
    """

    x_scale: np.ndarray
    x_offset: np.ndarray
    u_scale: np.ndarray
    u_offset: np.ndarray
    sigma_scale: float = 1.0
    sigma_offset: float = 0.0


# --------------------------------------------------------------------------------------------
# Problem protocol
# --------------------------------------------------------------------------------------------


@runtime_checkable
class SCvxProblem(Protocol):
    """What a guidance problem supplies to :class:`SCvxSolver`.

    Shapes: X (N, n_x), U (N, n_u) batches of states/controls, N any.
    In ``constraints`` and ``cost``, ``x`` (K, n_x) and ``u`` (K, n_u) are cvxpy affine
    expressions in physical units, ``sigma`` the final time (a cvxpy scalar expression when
    ``free_final_time`` else a float), and ``data`` holds, under the keys and shapes that
    ``reference_data`` returns, either cvxpy Parameters (parametric build) or numpy arrays
    (rebuild) with the values computed from the current reference. Use ``data`` only in
    DPP-compliant ways (affine, or parameter times variable).
    """

    n_x: int
    n_u: int
    free_final_time: bool

    def dynamics(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """f(x, u) per node -> (N, n_x), time derivative w.r.t. physical time."""

    def jacobians(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(df/dx (N, n_x, n_x), df/du (N, n_x, n_u))."""

    def scaling(self) -> Scaling:
        """Affine scaling of states, controls and final time."""

    # Optional: ``discretize(X, U, sigma, *, hold, free_final_time, substeps) -> Discretization``
    # replaces the engine's generic scheme (guidance.discretize.discretize) for this problem. Its
    # ``x_prop`` must be the nonlinear propagation: the defects and the converged solution's
    # dynamic feasibility rest on it, while A, Bm, Bp, S only steer the iterations.

    # Optional: ``cost_value(X, U, sigma, data) -> float`` evaluates ``cost`` on numpy arrays
    # (the adaptive trust region's merit); without it the engine evaluates the cvxpy expression,
    # which is exact but slow.

    def initial_guess(self, K: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(X (K, n_x), U (K, n_u), sigma [s])."""

    def reference_data(self, X: np.ndarray, U: np.ndarray, sigma: float) -> dict[str, np.ndarray]:
        """Numerical arrays the convex constraints/cost take from the reference."""

    def constraints(
        self, x: cp.Expression, u: cp.Expression, sigma: Any, data: Mapping[str, Any]
    ) -> list[cp.Constraint]:
        """Convex (or linearised) path and boundary constraints."""

    def cost(self, x: cp.Expression, u: cp.Expression, sigma: Any, data: Mapping[str, Any]) -> cp.Expression:
        """Convex cost (without the engine's virtual-control and trust-region terms)."""


# --------------------------------------------------------------------------------------------
# Jacobian check
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JacobianCheck:
    """Max abs errors of analytic vs central-difference Jacobians, and their max magnitudes."""

    err_A: float
    err_B: float
    scale_A: float
    scale_B: float

    @property
    def rel_err(self) -> float:
        return max(self.err_A / max(self.scale_A, 1.0), self.err_B / max(self.scale_B, 1.0))


def check_jacobians(problem: SCvxProblem, X: np.ndarray, U: np.ndarray, eps: float = 1e-6) -> JacobianCheck:
    """Compare ``problem.jacobians`` with central finite differences of ``problem.dynamics``
    at the batch (X (N, n), U (N, m)); perturbations are vectorised over the batch."""
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    A, B = problem.jacobians(X, U)
    n, m = X.shape[1], U.shape[1]
    A_fd = np.empty_like(A)
    B_fd = np.empty_like(B)
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        A_fd[:, :, j] = (problem.dynamics(X + d, U) - problem.dynamics(X - d, U)) / (2 * eps)
    for j in range(m):
        d = np.zeros(m)
        d[j] = eps
        B_fd[:, :, j] = (problem.dynamics(X, U + d) - problem.dynamics(X, U - d)) / (2 * eps)
    return JacobianCheck(
        err_A=float(np.max(np.abs(A - A_fd))),
        err_B=float(np.max(np.abs(B - B_fd))),
        scale_A=float(np.max(np.abs(A_fd))),
        scale_B=float(np.max(np.abs(B_fd))),
    )


# --------------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------------

_OK_STATUSES = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


@dataclass
class _Subproblem:
    """The cvxpy objects of one formulation (built once, or once per iteration)."""

    problem: cp.Problem
    xh: cp.Variable
    uh: cp.Variable
    sh: cp.Variable | None
    nu: cp.Variable  # w_v * nu (see _formulate)
    cost: cp.Expression
    params: dict[str, cp.Parameter] = field(default_factory=dict)
    data_params: dict[str, cp.Parameter] = field(default_factory=dict)


class SCvxSolver:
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
        self._subs: dict[str, _Subproblem] = {}  # parametric builds, one per trust-region variant
        self._fixed_sigma: float | None = None

    # ---- scaling helpers -------------------------------------------------------------------
    def _to_hat(self, X, U, sigma):
        return (X - self._cx) / self._sx, (U - self._cu) / self._su, (sigma - self._cs) / self._ss

    def _scaled_model(self, d: Discretization) -> dict[str, np.ndarray]:
        """Discrete model in scaled variables (see module docstring)."""
        sx, su, cx, cu = self._sx, self._su, self._cx, self._cu
        inv = 1.0 / sx[None, :, None]
        Ah = d.A * sx[None, None, :] * inv
        Bmh = d.Bm * su[None, None, :] * inv
        Bph = d.Bp * su[None, None, :] * inv
        Sh = d.S * self._ss / sx[None, :]
        wh = (d.A @ cx + (d.Bm + d.Bp) @ cu + d.S * self._cs + d.w - cx) / sx[None, :]
        out = {f"A{j}": Ah[:, :, j] for j in range(sx.size)}
        out.update({f"Bm{j}": Bmh[:, :, j] for j in range(su.size)})
        out.update({f"Bp{j}": Bph[:, :, j] for j in range(su.size)})
        out["S"] = Sh
        out["w"] = wh
        return out

    # ---- formulation -------------------------------------------------------------------------
    def _formulate(
        self, model: Mapping[str, Any], ref: Mapping[str, Any], data: Mapping[str, Any], sigma_fixed: float
    ) -> _Subproblem:
        """Build the subproblem; model/ref/data values are Parameters or arrays alike."""
        st, pr = self.settings, self.problem
        K, n, m = st.K, pr.n_x, pr.n_u
        xh = cp.Variable((K, n), name="xh")
        uh = cp.Variable((K, m), name="uh")
        nu = cp.Variable((K - 1, n), name="nu")
        sh = cp.Variable(name="sh") if pr.free_final_time else None

        # Dynamics as elementwise products with per-column parameter arrays: DPP-friendly and
        # one (K-1, n) constraint for all intervals.
        terms = [cp.multiply(model[f"A{j}"], xh[:-1, j : j + 1]) for j in range(n)]
        terms += [cp.multiply(model[f"Bm{j}"], uh[:-1, j : j + 1]) for j in range(m)]
        if st.hold == "foh":
            terms += [cp.multiply(model[f"Bp{j}"], uh[1:, j : j + 1]) for j in range(m)]
        if sh is not None:
            terms.append(model["S"] * sh)
        # The variable is nuh = w_v nu: the objective carries ||nuh||_1 (weight 1) and the dynamics
        # nuh / w_v. Written as w_v ||nu||_1, the 1e5 weight sits in Clarabel's cost vector, whose
        # norm scales its dual-residual test, and the subproblems came back ~1e-2 inaccurate in flat
        # directions (steps never fell below Delta_tol; docs/guidance.md, "Virtual control").
        rhs = cp.sum(terms) + model["w"] + nu / st.w_v
        cons = [xh[1:] == rhs]

        x = xh @ np.diag(self._sx) + self._cx[None, :]
        u = uh @ np.diag(self._su) + self._cu[None, :]
        sigma = sh * self._ss + self._cs if sh is not None else sigma_fixed
        cons += list(pr.constraints(x, u, sigma, data))
        cost = pr.cost(x, u, sigma, data)

        dx = xh - ref["xh"]
        du = uh - ref["uh"]
        objective = cost + cp.sum(cp.abs(nu))
        if st.trust_region == "penalized":
            tr = cp.sum_squares(dx) + cp.sum_squares(du)
            if sh is not None:
                tr = tr + cp.square(sh - ref["sh"])
            objective = objective + st.w_delta * tr
        else:
            cons.append(cp.norm(cp.hstack([dx, du]), 2, axis=1) <= ref["eta"])
            if sh is not None:
                cons.append(cp.abs(sh - ref["sh"]) <= ref["eta"])
            if st.w_delta > 0:
                objective = objective + st.w_delta * (cp.sum_squares(dx) + cp.sum_squares(du))
        problem = cp.Problem(cp.Minimize(objective), cons)
        return _Subproblem(problem=problem, xh=xh, uh=uh, sh=sh, nu=nu, cost=cost)

    def _build_parametric(self, model_vals, ref_vals, data_vals, sigma_fixed) -> _Subproblem:
        model_p = {k: cp.Parameter(v.shape, name=k) for k, v in model_vals.items()}
        ref_p = {k: cp.Parameter(np.shape(v), name=k) for k, v in ref_vals.items()}
        data_p = {k: cp.Parameter(np.shape(v), name=f"data_{k}") for k, v in data_vals.items()}
        sub = self._formulate(model_p, ref_p, data_p, sigma_fixed)
        if not sub.problem.is_dcp(dpp=True):
            raise SCvxError(
                "the subproblem is not DPP; use SCvxSettings(build='rebuild') or make "
                "the problem's use of reference data DPP-compliant"
            )
        sub.params = {**model_p, **ref_p}
        sub.data_params = data_p
        return sub

    @staticmethod
    def _fill(sub: _Subproblem, model_vals, ref_vals, data_vals) -> None:
        # cvxpy validates every assignment; values that did not change (the initial state, the
        # wind directions within a solve) are skipped
        for params, vals in ((sub.params, model_vals), (sub.params, ref_vals), (sub.data_params, data_vals)):
            for k, v in vals.items():
                par = params[k]
                old = par.value
                if old is None or np.shape(old) != np.shape(v) or not np.array_equal(old, v):
                    par.value = v

    # ---- main loop -----------------------------------------------------------------------------
    def _check_guess(self, X, U, sigma) -> tuple[np.ndarray, np.ndarray, float]:
        K, n, m = self.settings.K, self.problem.n_x, self.problem.n_u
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

    def _discretize(self, X, U, sigma) -> Discretization:
        custom = getattr(self.problem, "discretize", None)
        if custom is not None:  # optional protocol hook: a problem's own (e.g. compiled) scheme
            return custom(
                X,
                U,
                sigma,
                hold=self.settings.hold,
                free_final_time=self.problem.free_final_time,
                substeps=self.settings.rk4_substeps,
            )
        return discretize(
            self.problem.dynamics,
            self.problem.jacobians,
            X,
            U,
            sigma,
            hold=self.settings.hold,
            free_final_time=self.problem.free_final_time,
            substeps=self.settings.rk4_substeps,
        )

    def _defects(self, d: Discretization, X) -> np.ndarray:
        return (d.x_prop - X[1:]) / self._sx[None, :]

    def _merit(self, X, U, sigma, d: Discretization, data) -> float:
        """Nonlinear merit: problem cost + w_v * ||defects||_1 (for the ratio test)."""
        fast = getattr(self.problem, "cost_value", None)
        if fast is not None:
            cval = float(fast(X, U, sigma, data))
        else:
            c = self.problem.cost(X, U, sigma, data)
            cval = float(c.value) if hasattr(c, "value") else float(c)
        return cval + self.settings.w_v * float(np.sum(np.abs(self._defects(d, X))))

    def solve(self, initial_guess: tuple[np.ndarray, np.ndarray, float] | None = None) -> SCvxResult:
        """Run SCvx from ``initial_guess`` (X, U, sigma), default ``problem.initial_guess(K)``.

        Pass the previous plan to warm-start a re-plan.
        """
        st, pr = self.settings, self.problem
        t_start = time.perf_counter()
        if initial_guess is None:
            initial_guess = pr.initial_guess(st.K)
        X, U, sigma = self._check_guess(*initial_guess)
        sigma_fixed = sigma
        d = self._discretize(X, U, sigma)
        if not all(np.all(np.isfinite(a)) for a in (d.A, d.Bm, d.Bp, d.w)):
            raise SCvxError("non-finite discretization at the initial guess (dynamics or Jacobians returned NaN/inf)")
        eta = st.eta0
        records: list[IterationRecord] = []
        status = SolveStatus.MAX_ITERATIONS
        message = ""
        solver_total = 0.0
        build_time = 0.0
        opts = dict(
            tol_gap_abs=st.solver_tol, tol_gap_rel=st.solver_tol, tol_feas=st.solver_tol, max_iter=st.solver_max_iter
        )
        if (
            self._subs
            and pr.free_final_time is False
            and self._fixed_sigma is not None
            and self._fixed_sigma != sigma_fixed
        ):
            self._subs.clear()  # fixed final time is baked into the build; rebuild for a new one

        for it in range(1, st.max_iterations + 1):
            t_it = time.perf_counter()
            data_vals = {k: np.asarray(v, dtype=float) for k, v in pr.reference_data(X, U, sigma).items()}
            Xh, Uh, shv = self._to_hat(X, U, sigma)
            model_vals = self._scaled_model(d)
            ref_vals: dict[str, Any] = {"xh": Xh, "uh": Uh}
            if pr.free_final_time:
                ref_vals["sh"] = np.asarray(shv)
            if st.trust_region == "adaptive":
                ref_vals["eta"] = np.asarray(eta)
            if st.build == "parametric":
                sub = self._subs.get(st.trust_region)
                if sub is None:
                    tb = time.perf_counter()
                    sub = self._subs[st.trust_region] = self._build_parametric(
                        model_vals, ref_vals, data_vals, sigma_fixed
                    )
                    self._fixed_sigma = sigma_fixed
                    build_time = time.perf_counter() - tb
                self._fill(sub, model_vals, ref_vals, data_vals)
            else:
                sub = self._formulate(model_vals, ref_vals, data_vals, sigma_fixed)
            tr_value = eta if st.trust_region == "adaptive" else st.w_delta
            try:
                sub.problem.solve(solver=cp.CLARABEL, **opts)
                cvx_status = str(sub.problem.status)
            except cp.SolverError as exc:
                cvx_status = f"solver_error: {exc}"
            stime = sub.problem.solver_stats.solve_time if sub.problem.solver_stats else None
            stime = float(stime) if stime is not None else 0.0
            solver_total += stime
            if cvx_status not in _OK_STATUSES or sub.xh.value is None:
                message = (
                    f"subproblem of iteration {it} failed: cvxpy status {cvx_status!r} (trust region {tr_value:g})"
                )
                logger.error("SCvx: %s", message)
                records.append(
                    IterationRecord(
                        it,
                        math.nan,
                        math.nan,
                        math.nan,
                        math.nan,
                        tr_value,
                        False,
                        cvx_status,
                        stime,
                        time.perf_counter() - t_it,
                    )
                )
                status = SolveStatus.FAILED
                break
            if cvx_status == cp.OPTIMAL_INACCURATE:
                logger.warning("SCvx: iteration %d subproblem solved inaccurately", it)
            Xn = sub.xh.value * self._sx + self._cx
            Un = sub.uh.value * self._su + self._cu
            sn = float(sub.sh.value) * self._ss + self._cs if sub.sh is not None else sigma
            nu_norm = float(np.sum(np.abs(sub.nu.value))) / st.w_v
            dz = np.hstack([sub.xh.value - Xh, sub.uh.value - Uh])
            step = float(np.max(np.linalg.norm(dz, axis=1)))
            if sub.sh is not None:
                step = max(step, abs(float(sub.sh.value) - float(shv)))
            cost_val = float(sub.cost.value)
            dn = self._discretize(Xn, Un, sn)
            finite = all(np.all(np.isfinite(a)) for a in (dn.A, dn.Bm, dn.Bp, dn.w))
            if not finite:
                message = f"non-finite discretization of the iteration-{it} solution"
                logger.error("SCvx: %s", message)
                records.append(
                    IterationRecord(
                        it,
                        cost_val,
                        math.nan,
                        nu_norm,
                        step,
                        tr_value,
                        False,
                        cvx_status,
                        stime,
                        time.perf_counter() - t_it,
                    )
                )
                status = SolveStatus.FAILED
                break
            defect = float(np.max(np.abs(self._defects(dn, Xn))))
            ratio = None
            accepted = True
            if st.trust_region == "adaptive":
                j_ref = self._merit(X, U, sigma, d, data_vals)
                j_new = self._merit(Xn, Un, sn, dn, data_vals)
                l_new = cost_val + st.w_v * nu_norm
                pred = j_ref - l_new
                ratio = 1.0 if abs(pred) < 1e-12 * max(1.0, abs(j_ref)) else (j_ref - j_new) / pred
                if ratio < st.rho0:
                    accepted = False
                    eta = max(eta / st.shrink, st.eta_min)
                elif ratio < st.rho1:
                    eta = max(eta / st.shrink, st.eta_min)
                elif ratio >= st.rho2:
                    eta = min(eta * st.grow, st.eta_max)
            rec = IterationRecord(
                it,
                cost_val,
                defect,
                nu_norm,
                step,
                tr_value,
                accepted,
                cvx_status,
                stime,
                time.perf_counter() - t_it,
                ratio,
            )
            records.append(rec)
            logger.debug(
                "SCvx it %d: cost %.6g defect %.3g |nu| %.3g step %.3g tr %.3g acc %s",
                it,
                cost_val,
                defect,
                nu_norm,
                step,
                tr_value,
                accepted,
            )
            if accepted:
                X, U, sigma, d = Xn, Un, sn, dn
                if nu_norm <= st.nu_tol and step <= st.delta_tol:
                    status = SolveStatus.CONVERGED
                    break
        if status is SolveStatus.MAX_ITERATIONS:
            last = records[-1]
            message = (
                f"not converged after {st.max_iterations} iterations: |nu| "
                f"{last.virtual_control_norm:.3g} (tol {st.nu_tol:g}), step "
                f"{last.step_size:.3g} (tol {st.delta_tol:g})"
            )
            # The result's status carries it; callers that cap iterations on purpose (the expert's
            # warm re-plans) would otherwise flood the log.
            logger.info("SCvx: %s", message)
        wall = time.perf_counter() - t_start
        logger.info(
            "SCvx: %s in %d iterations, %.3f s wall, %.3f s solver", status.value, len(records), wall, solver_total
        )
        return SCvxResult(
            status=status,
            X=X,
            U=U,
            sigma=float(sigma),
            iterations=tuple(records),
            wall_time_s=wall,
            solver_time_s=solver_total,
            message=message,
            first_build_time_s=build_time,
        )
