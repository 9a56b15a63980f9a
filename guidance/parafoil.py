"""SCvx guidance of the simulated parafoil on the environment's own 6DoF dynamics.

The states are the simulator's 15 (NED position and velocity, quaternion, body rates, actual
brake deflections; ``titan_env.core.dynamics``) and the controls are the two brake commands, so
the plan is flown by the same equations that were linearised: ``ParafoilProblem.dynamics`` *is*
``titan_env.core.dynamics.derivative`` (batch form) and its Jacobians are that function's complex-
step derivatives. The final time is free (time dilation): touchdown is the node where the altitude
reaches 0. See docs/guidance.md, "Parafoil guidance", for the formulation and its deviations.

Convex subproblem (physical units, NED; K nodes, k = 0..K-1):

    min  w_miss ||r_xy,K-1||_2 + w_u dt_nom sum_k (ds_k^2 + da_k^2) + w_d dt_nom sum_k ||r_xy,k||^2
         + w_head (|n_perp . v_xy,K-1| + max(0, n_wind . v_xy,K-1))
    s.t. x_0 = x(now),  h_K-1 = 0                                   (touchdown at the last node)
         + w_gs sum_k max(0, tan(gamma_gs) (||r_xy,k|| - r_apex) - h_k)  (glide slope, eq. 34)
         ||(q1, q2)_k|| <= sin(theta_max / 2)                        (tilt, eq. 36, body z vs down)
         ||omega_k|| <= omega_max                                    (eq. 38)
         alpha(x_ref,k) + grad alpha . (x_k - x_ref,k) <= alpha_max  (eq. 37, linearised)
         0 <= u_k <= 1,  |u_k+1 - u_k| <= rate_max sigma / (K - 1)   (brake range and rate)
         sigma_min <= sigma <= sigma_max
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numba as nb
import numpy as np

from titan_env.core.dynamics import (
    Model,
    aero_loads,
    derivative,
    derivative_batch,
    integrate,
    jacobians,
    jacobians_batch,
    simulate,
)
from titan_env.core.validation import check_range

from .discretize import Discretization, discretize
from .scvx import TRUST_REGIONS, Scaling, SCvxResult, SCvxSettings, SCvxSolver

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ParafoilGuidanceSettings:
    """Parafoil guidance problem settings (SI, radians).

    glide_slope: gamma_gs [rad] (Table 3: 20 deg); cone_apex_radius: radius [m] of the cone at
    ground level, so that the cone bounds the approach without forcing a zero miss by itself.
    tilt_max: theta_max [rad] (Table 3: 90 deg); omega_max: [rad/s] (Table 3: 30 deg/s);
    alpha_max: canopy angle of attack bound [rad] (Table 3: 45 deg).
    brake_rate_max: brake command rate bound [1/s] (full travel in 1/rate seconds).
    w_miss [1/m], w_effort [1/s], w_heading [s/m], w_glide_slope [1/m] (exact penalty on the
    glide-slope violation, summed over nodes), w_distance [1/(m^2 s)] (running squared horizontal
    distance from the target, smooth so that SCvx converges fast): cost weights; heading_min_wind,
    heading_full_wind: the into-the-wind touchdown term is off below the first estimated wind
    speed [m/s] and ramps up to w_heading at the second (a weak wind's direction is noise).
    nominal_dt: node spacing [s] used for the effort weight (the flight's dt is sigma/(K-1)).
    sigma_min, sigma_max: bounds on the time to touchdown [s].
    brake_margin, brake_margin_ramp: constraint tightening against the unknown wind (robust MPC):
        a re-plan's brake commands at node time t from its start stay within [m(t), 1 - m(t)],
        m(t) = brake_margin * min(1, t / brake_margin_ramp), t and the ramp in [s], so that the
        flight keeps turn and glide authority in reserve for the disturbances later re-plans will
        meet; the near nodes, which the flight flies next, keep the full range. A cold plan is
        untightened, or, given its first re-plan's time t_r (``ParafoilPlanner.plan``), tightened
        with the ramp starting at t_r (tightened from t = 0 its constant-brake start converges far
        less reliably; docs/guidance.md).
    """

    glide_slope: float = math.radians(20.0)
    cone_apex_radius: float = 10.0
    tilt_max: float = math.radians(90.0)
    omega_max: float = math.radians(30.0)
    alpha_max: float = math.radians(45.0)
    brake_rate_max: float = 1.0
    w_miss: float = 1.0
    w_effort: float = 0.01
    w_heading: float = 1.0
    w_glide_slope: float = 100.0
    w_distance: float = 0.0
    heading_min_wind: float = 0.2
    heading_full_wind: float = 1.0
    nominal_dt: float = 1.0
    sigma_min: float = 0.5
    sigma_max: float = 400.0
    brake_margin: float = 0.1
    brake_margin_ramp: float = 10.0

    def __post_init__(self) -> None:
        check_range(self, "glide_slope", 0.0, math.pi / 2, hi_open=True)
        check_range(self, "cone_apex_radius", 0.0, 1e4)
        check_range(self, "tilt_max", 0.0, math.pi, lo_open=True)
        check_range(self, "omega_max", 0.0, 10.0, lo_open=True)
        check_range(self, "alpha_max", 0.0, math.pi / 2, lo_open=True)
        check_range(self, "brake_rate_max", 0.0, 1e3, lo_open=True)
        for name in ("w_miss", "w_effort", "w_heading", "w_glide_slope", "w_distance", "heading_min_wind"):
            check_range(self, name, 0.0, 1e6)
        check_range(self, "heading_full_wind", self.heading_min_wind, 1e3, lo_open=True)
        check_range(self, "nominal_dt", 1e-3, 100.0)
        check_range(self, "sigma_min", 1e-3, 1e4)
        check_range(self, "sigma_max", self.sigma_min, 1e5)
        check_range(self, "brake_margin", 0.0, 0.5, hi_open=True)
        check_range(self, "brake_margin_ramp", 0.0, 1e4, lo_open=True)


@nb.njit(cache=True)
def _alpha_and_gradient(X, w, p):
    """Canopy angle of attack (K,) and its gradient w.r.t. the state (K, 15), complex step."""
    K, n = X.shape
    a = np.empty(K)
    g = np.empty((K, n))
    for k in range(K):
        _, _, al, _, _ = aero_loads(X[k], w, p)
        a[k] = al
        xc = X[k].astype(np.complex128)
        for j in range(n):
            xc[j] += 1e-30j
            _, _, ac, _, _ = aero_loads(xc, w, p)
            g[k, j] = ac.imag / 1e-30
            xc[j] = X[k, j]
    return a, g


@nb.njit(cache=True)
def _discretize_foh(X, U, sigma, w, p, substeps, free_final_time, jacobian_hold):
    """FOH discretization of dx/dtau = sigma f(x, u) on K uniform nodes, compiled.

    The state is propagated with full RK4 (``x_prop`` is the nonlinear flow, to RK4 accuracy). The
    variational equations for Phi, Bm, Bp and S use RK4 with the Jacobians frozen at a substep's
    midpoint stage, refreshed after ``jacobian_hold`` seconds of substeps: one complex-step
    Jacobian per that many substeps instead of four per substep. ``substeps`` (K-1,) gives each
    interval its own number of RK4 substeps. That approximates only the linearisation,
    which steers the SCvx iterations; the defects, and hence the dynamic feasibility of a
    converged plan, come from the exact propagation.
    """
    K, n = X.shape
    m = U.shape[1]
    A_out = np.empty((K - 1, n, n))
    Bm_out = np.zeros((K - 1, n, m))
    Bp_out = np.zeros((K - 1, n, m))
    S_out = np.zeros((K - 1, n))
    x_prop = np.empty((K - 1, n))
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xt = np.empty(n)
    for k in range(K - 1):
        x = X[k].copy()
        Phi = np.eye(n)
        Bm = np.zeros((n, m))
        Bp = np.zeros((n, m))
        S = np.zeros(n)
        ns = substeps[k]
        h = 1.0 / ((K - 1) * ns)
        sh = sigma * h
        jacobian_every = max(1, int(jacobian_hold / sh)) if sh > 0.0 else 1
        for i in range(ns):
            l0, lh, l1 = i / ns, (i + 0.5) / ns, (i + 1.0) / ns
            u0 = (1.0 - l0) * U[k] + l0 * U[k + 1]
            uh = (1.0 - lh) * U[k] + lh * U[k + 1]
            u1 = (1.0 - l1) * U[k] + l1 * U[k + 1]
            derivative(x, u0, w, p, k1)
            for j in range(n):
                xt[j] = x[j] + 0.5 * sh * k1[j]
            derivative(xt, uh, w, p, k2)
            for j in range(n):
                xt[j] = x[j] + 0.5 * sh * k2[j]
            if i % jacobian_every == 0:
                A, B = jacobians(xt, uh, w, p)  # the midpoint stage
            derivative(xt, uh, w, p, k3)
            for j in range(n):
                xt[j] = x[j] + sh * k3[j]
            derivative(xt, u1, w, p, k4)
            # variational equations, Y' = sigma (A Y + G(tau)), RK4 with A frozen
            M = sigma * A
            Bs = sigma * B
            P1 = M @ Phi
            P2 = M @ (Phi + 0.5 * h * P1)
            P3 = M @ (Phi + 0.5 * h * P2)
            P4 = M @ (Phi + h * P3)
            Phi = Phi + h / 6.0 * (P1 + 2.0 * P2 + 2.0 * P3 + P4)
            for Y, c in ((Bm, 0), (Bp, 1)):
                g0 = Bs * (l0 if c == 1 else 1.0 - l0)
                gh = Bs * (lh if c == 1 else 1.0 - lh)
                g1 = Bs * (l1 if c == 1 else 1.0 - l1)
                Q1 = M @ Y + g0
                Q2 = M @ (Y + 0.5 * h * Q1) + gh
                Q3 = M @ (Y + 0.5 * h * Q2) + gh
                Q4 = M @ (Y + h * Q3) + g1
                Y += h / 6.0 * (Q1 + 2.0 * Q2 + 2.0 * Q3 + Q4)
            if free_final_time:
                s1 = M @ S + k1
                s2 = M @ (S + 0.5 * h * s1) + k2
                s3 = M @ (S + 0.5 * h * s2) + k3
                s4 = M @ (S + h * s3) + k4
                S = S + h / 6.0 * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
            for j in range(n):
                x[j] = x[j] + sh / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        x_prop[k] = x
        A_out[k] = Phi
        Bm_out[k] = Bm
        Bp_out[k] = Bp
        S_out[k] = S
    return A_out, Bm_out, Bp_out, S_out, x_prop


def brakes_from(ds: float, da: float) -> np.ndarray:
    """Brake commands (left, right) for symmetric ds and asymmetric da (eqs. 9-10), in [0, 1]."""
    return np.clip(np.array([ds - 0.5 * da, ds + 0.5 * da]), 0.0, 1.0)


def resample(T: np.ndarray, X: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of a state history X (N, n) at times t, quaternion renormalised."""
    out = np.column_stack([np.interp(t, T, X[:, i]) for i in range(X.shape[1])])
    out[:, 6:10] /= np.linalg.norm(out[:, 6:10], axis=1, keepdims=True)
    return out


class ParafoilProblem:
    """The SCvx problem of landing the simulated parafoil (see the module docstring).

    ``x0`` (15,) and ``wind_N`` (3,) are the current state and the wind estimate the plan assumes
    (NED); set them before each solve. They enter the cvxpy problem as parameters, so a re-plan
    reuses the compiled problem.
    """

    n_x = 15
    n_u = 2
    free_final_time = True
    #: time [s] over which ``_discretize_foh`` holds one complex-step Jacobian (at least one
    #: substep): the linearisation that steers SCvx and the expert's LQR, never the propagation
    jacobian_hold = 0.5
    #: RK4 substeps of each interval (K-1,), set by the planner per solve; None: the engine's
    #: single ``substeps`` for every interval
    interval_substeps: np.ndarray | None = None
    #: whether the brake range is tightened by ``settings.brake_margin`` (the planner sets it per solve)
    tightened = False
    #: plan time [s] at which the tightening ramp starts (0 for a re-plan; a cold plan that knows
    #: when its first re-plan comes starts the ramp there, see ``ParafoilPlanner.plan``)
    tighten_from = 0.0

    def __init__(
        self,
        model: Model,
        x0: np.ndarray,
        wind_N: np.ndarray | None = None,
        settings: ParafoilGuidanceSettings | None = None,
    ) -> None:
        self.model = model
        self.settings = settings or ParafoilGuidanceSettings()
        self.x0 = np.asarray(x0, dtype=float).copy()
        self.wind_N = np.zeros(3) if wind_N is None else np.asarray(wind_N, dtype=float).copy()

    # -- dynamics: the simulator's own --------------------------------------------------------
    def dynamics(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return derivative_batch(np.ascontiguousarray(X), np.ascontiguousarray(U), self.wind_N, self.model.p)

    def jacobians(self, X: np.ndarray, U: np.ndarray):
        return jacobians_batch(np.ascontiguousarray(X), np.ascontiguousarray(U), self.wind_N, self.model.p)

    def discretize(self, X, U, sigma, *, hold="foh", free_final_time=True, substeps=8) -> Discretization:
        """The engine's discretization hook: a compiled FOH scheme (``_discretize_foh``)."""
        if hold != "foh":
            return discretize(
                self.dynamics,
                self.jacobians,
                X,
                U,
                sigma,
                hold=hold,
                free_final_time=free_final_time,
                substeps=substeps,
            )
        X = np.ascontiguousarray(X, dtype=float)
        U = np.ascontiguousarray(U, dtype=float)
        n_int = X.shape[0] - 1
        per = self.interval_substeps
        if per is None or len(per) != n_int:
            per = np.full(n_int, int(substeps), dtype=np.int64)
        A, Bm, Bp, S, x_prop = _discretize_foh(
            X, U, float(sigma), self.wind_N, self.model.p, per, bool(free_final_time), float(self.jacobian_hold)
        )
        w = (
            x_prop
            - np.einsum("kij,kj->ki", A, X[:-1])
            - np.einsum("kij,kj->ki", Bm, U[:-1])
            - np.einsum("kij,kj->ki", Bp, U[1:])
            - S * sigma
        )
        return Discretization(A=A, Bm=Bm, Bp=Bp, S=S, w=w, x_prop=x_prop)

    def scaling(self) -> Scaling:
        x_scale = np.array([50.0] * 3 + [5.0] * 3 + [1.0] * 4 + [0.2] * 3 + [1.0] * 2)
        return Scaling(
            x_scale=x_scale,
            x_offset=np.zeros(15),
            u_scale=np.ones(2),
            u_offset=np.zeros(2),
            sigma_scale=50.0,
            sigma_offset=0.0,
        )

    # -- initial guess: the best constant-brake glide -------------------------------------------
    def initial_guess(self, K: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Searches constant brake settings (ds, da) for the touchdown closest to the target, then
        samples that flight at K nodes. Cheap (compiled rollouts at 0.5 s steps)."""
        p, w = self.model.p, self.wind_N
        best = None
        m = self.settings.brake_margin * self.tightened  # the guess respects the tightened range
        # RK4 steps of at most 0.1 s with h |lambda| <= 2 at the start (RK4's real stability limit
        # is 2.785; the fastest body mode, roll subsidence, has |lambda| ~ 20 1/s at the paper's
        # fast start and ~ 9 1/s in the trim glide); a guess needs no more accuracy than that.
        A, _ = self.jacobians(self.x0[None, :], np.full((1, 2), 0.5))
        rho = float(np.max(np.abs(np.linalg.eigvals(A[0]))))
        substeps = max(5, math.ceil(0.5 * rho / 2.0))
        for ds in (0.0, 0.5, 1.0):
            for da in np.linspace(-1.0, 1.0, 13):
                u = np.clip(brakes_from(ds, da), m, 1.0 - m)
                T, X, touched = simulate(self.x0, u, w, p, 0.5, substeps, 1200)
                miss = math.hypot(X[-1, 0], X[-1, 1]) if touched else math.inf
                if best is None or miss < best[0]:
                    best = (miss, u, T, X)
        miss, u, T, X = best
        if not math.isfinite(miss):
            raise RuntimeError(f"no constant-brake glide from {self.x0[:3]} reaches the ground in 600 s")
        t = np.linspace(0.0, T[-1], K)
        return resample(T, X, t), np.tile(u, (K, 1)), float(T[-1])

    def brake_margins(self, K: int, sigma: float) -> np.ndarray:
        """Brake-range tightening (K, 2) at the K nodes of a plan lasting sigma [s] (see settings)."""
        s = self.settings
        t = np.linspace(0.0, float(sigma), K)
        m = s.brake_margin * self.tightened * np.clip((t - self.tighten_from) / s.brake_margin_ramp, 0.0, 1.0)
        return np.repeat(m[:, None], 2, axis=1)

    # -- convex pieces -----------------------------------------------------------------------------
    def reference_data(self, X: np.ndarray, U: np.ndarray, sigma: float) -> dict[str, np.ndarray]:
        alpha, grad = _alpha_and_gradient(np.ascontiguousarray(X), self.wind_N, self.model.p)
        w = self.wind_N[:2]
        speed = float(np.hypot(*w))
        s = self.settings
        if speed > s.heading_min_wind:
            # ramps in between heading_min_wind and heading_full_wind: into a weak wind of
            # uncertain direction the heading is worth little against the miss distance
            n = w / speed
            k = s.w_heading * min(1.0, (speed - s.heading_min_wind) / (s.heading_full_wind - s.heading_min_wind))
            cross, up = k * np.array([-n[1], n[0]]), k * n
        else:
            cross, up = np.zeros(2), np.zeros(2)
        return {
            "x0": self.x0,
            "u_margin": self.brake_margins(X.shape[0], sigma),
            "alpha_grad": grad,
            "alpha_off": alpha - np.sum(grad * X, axis=1),
            "cross_dir": cross,
            "wind_dir": up,
        }

    def cost_value(self, X, U, sigma, data: Mapping[str, Any]) -> float:
        """:meth:`cost` evaluated on numpy arrays (the engine's merit hook)."""
        return float(sum(cost_terms(self, X, U, data).values()))

    def constraints(self, x, u, sigma, data: Mapping[str, Any]) -> list:
        s = self.settings
        K = x.shape[0]
        # Path constraints hold from node 1 on: node 0 is the measured state, which a gust may have
        # pushed over a bound; the glide slope is an exact L1 penalty (``cost``) for the same reason.
        xs = x[1:]
        cons = [
            x[0, :] == data["x0"],
            x[K - 1, 2] == 0.0,
            cp.norm(xs[:, 7:9], 2, axis=1) <= math.sin(s.tilt_max / 2.0),  # eq. 36: 1-2(q1^2+q2^2) >= cos
            cp.norm(xs[:, 10:13], 2, axis=1) <= s.omega_max,  # eq. 38
            data["alpha_off"][1:] + cp.sum(cp.multiply(data["alpha_grad"][1:], xs), axis=1) <= s.alpha_max,
            u >= data["u_margin"],
            u <= 1.0 - data["u_margin"],
            cp.abs(u[1:] - u[:-1]) <= s.brake_rate_max / (K - 1) * sigma,
            sigma >= s.sigma_min,
            sigma <= s.sigma_max,
        ]
        return cons

    def cost(self, x, u, sigma, data: Mapping[str, Any]):
        s = self.settings
        K = x.shape[0]
        ds = 0.5 * (u[:, 0] + u[:, 1])
        da = u[:, 1] - u[:, 0]
        v_f = x[K - 1, 3:5]
        # eq. 34 as an exact penalty: tan(gamma) (||r_xy|| - r_apex) - h <= 0
        cone = cp.sum(
            cp.pos(math.tan(s.glide_slope) * (cp.norm(x[1:, 0:2], 2, axis=1) - s.cone_apex_radius) + x[1:, 2])
        )
        # running distance from the target: keeps the energy-burning loiter close to it, a margin
        # against the wind the plan cannot know
        dist = cp.sum_squares(x[1:, 0:2])
        return (
            s.w_miss * cp.norm(x[K - 1, 0:2], 2)
            + s.w_glide_slope * cone
            + s.w_distance * s.nominal_dt * dist
            + s.w_effort * s.nominal_dt * (cp.sum_squares(ds) + cp.sum_squares(da))
            + cp.abs(data["cross_dir"] @ v_f)
            + cp.pos(data["wind_dir"] @ v_f)
        )


def cost_terms(
    problem: ParafoilProblem, X: np.ndarray, U: np.ndarray, data: Mapping[str, Any] | None = None
) -> dict[str, float]:
    """The plan cost's terms evaluated on a trajectory (diagnostics, reports and the SCvx merit);
    ``data`` defaults to the problem's reference data at (X, U)."""
    s = problem.settings
    d = problem.reference_data(X, U, 0.0) if data is None else data
    ds, da = 0.5 * (U[:, 0] + U[:, 1]), U[:, 1] - U[:, 0]
    r = np.linalg.norm(X[:, 0:2], axis=1)
    cone = np.maximum(0.0, math.tan(s.glide_slope) * (r[1:] - s.cone_apex_radius) + X[1:, 2])
    v_f = X[-1, 3:5]
    return {
        "miss": s.w_miss * r[-1],
        "effort": s.w_effort * s.nominal_dt * float(ds @ ds + da @ da),
        "glide_slope": s.w_glide_slope * float(cone.sum()),
        "distance": s.w_distance * s.nominal_dt * float(r[1:] @ r[1:]),
        "heading": float(abs(d["cross_dir"] @ v_f) + max(0.0, d["wind_dir"] @ v_f)),
    }


@dataclass(frozen=True)
class Plan:
    """A solved plan: node times t (K,) [s from the plan's start], states X (K, 15), commands
    U (K, 2) (first-order hold between nodes), and the SCvx result."""

    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    result: SCvxResult

    @property
    def t_f(self) -> float:
        return float(self.t[-1])

    def control(self, t: float) -> np.ndarray:
        """Commanded brakes at time t [s] since the plan's start (held at the ends)."""
        return np.array([np.interp(t, self.t, self.U[:, 0]), np.interp(t, self.t, self.U[:, 1])])

    def state(self, t: float) -> np.ndarray:
        return resample(self.t, self.X, np.array([t]))[0]

    def shifted(self, dt: float, K: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Warm start for a re-plan ``dt`` seconds later: the rest of this plan on K nodes."""
        t_go = max(self.t_f - dt, 1e-3)
        t = dt + np.linspace(0.0, t_go, K)
        U = np.column_stack([np.interp(t, self.t, self.U[:, j]) for j in range(2)])
        return resample(self.t, self.X, t), U, t_go


def propagate(
    model: Model, x0: np.ndarray, plan: Plan, wind_N: np.ndarray, dt: float = 0.1, substeps: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Fly the plan's commands open loop on the nonlinear dynamics (commands sampled every dt as
    the environment does). Returns (times (N,), states (N, 15)), ending at touchdown."""
    x = np.asarray(x0, dtype=float).copy()
    T, X = [0.0], [x.copy()]
    t = 0.0
    for _ in range(int(plan.t_f / dt) + 200):
        x, el, touched, finite = integrate(x, plan.control(t), wind_N, model.p, dt, substeps)
        t += el
        T.append(t)
        X.append(x.copy())
        if touched or not finite:
            break
    return np.array(T), np.array(X)


class ParafoilPlanner:
    """Plans (and re-plans) with SCvx on :class:`ParafoilProblem`. The cvxpy problem is compiled on
    the first plan and reused for every re-plan.

    A cold plan (no ``warm``) runs the SCvx settings as given (Table 3's penalised trust region by
    default), which moves far from the constant-brake guess in few iterations. A warm re-plan uses
    ``replan_trust_region`` (default "adaptive": a hard radius with the ratio test) and the
    tightened brake range: the penalised variant with Table 3's small w_Delta lets late re-plans
    chatter between bang-bang brake profiles whose iterates are not dynamically feasible, so that
    the flown plan's own touchdown drifted metres from the target (docs/guidance.md).
    """

    #: RK4 steps of the discretization satisfy h * rho(df/dx) <= stability_margin along the
    #: guess (RK4's real stability limit is 2.785); the fastest body mode, roll subsidence, has
    #: |lambda| ~ 20 1/s at the paper's fast start and ~ 9 1/s in the trim glide.
    stability_margin = 2.0
    max_substep = 0.5

    def __init__(
        self,
        model: Model,
        settings: ParafoilGuidanceSettings | None = None,
        scvx: SCvxSettings | None = None,
        replan_trust_region: str | None = "adaptive",
    ) -> None:
        if replan_trust_region is not None and replan_trust_region not in TRUST_REGIONS:
            raise ValueError(
                f"replan_trust_region = {replan_trust_region!r}; allowed: {list(TRUST_REGIONS)} "
                "or None (the SCvx settings' own)"
            )
        self.replan_trust_region = replan_trust_region
        self.problem = ParafoilProblem(model, np.zeros(15), None, settings)
        self.scvx = scvx or SCvxSettings(K=20, max_iterations=10, build="parametric")
        self.solver = SCvxSolver(self.problem, self.scvx)

    def plan(
        self,
        x0: np.ndarray,
        wind_N: np.ndarray,
        warm: Plan | None = None,
        elapsed: float = 0.0,
        max_iterations: int | None = None,
        first_replan: float | None = None,
    ) -> Plan:
        """A plan from state x0 (15,) in wind wind_N (3,) NED; warm-started from ``warm`` shifted by
        ``elapsed`` seconds when given, else from the constant-brake search.

        first_replan: for a cold plan, when [s] the first re-plan will come. The cold plan is then
        tightened as that re-plan will be (the ramp starting at ``first_replan``), so the first
        re-plan starts from a reference already inside its brake range. None: untightened."""
        self.problem.x0 = np.asarray(x0, dtype=float).copy()
        self.problem.wind_N = np.asarray(wind_N, dtype=float).copy()
        K = self.scvx.K
        if first_replan is not None and not (math.isfinite(first_replan) and first_replan >= 0.0):
            raise ValueError(f"first_replan = {first_replan!r}; allowed: a time >= 0 [s] or None")
        self.problem.tightened = warm is not None or first_replan is not None
        self.problem.tighten_from = 0.0 if warm is not None or first_replan is None else float(first_replan)
        if warm is not None:
            X, U, sigma = warm.shifted(elapsed, K)
            X[0] = self.problem.x0
            # a reference inside the tightened brake range: the adaptive trust region's hard radius
            # could otherwise leave no feasible step once it has shrunk (the first re-plan starts
            # from the untightened first plan)
            m = self.problem.brake_margins(K, sigma)
            U = np.clip(U, m, 1.0 - m)
        else:
            X, U, sigma = self.problem.initial_guess(K)
        # RK4 substeps of each interval from the guess's fastest mode at its two nodes and the
        # node spacing (the fast start's transient needs short steps, the trim glide does not).
        A, _ = self.problem.jacobians(X, U)
        rho = np.max(np.abs(np.linalg.eigvals(A)), axis=1)
        h = np.minimum(self.max_substep, self.stability_margin / np.maximum(np.maximum(rho[:-1], rho[1:]), 1e-6))
        per = np.maximum(2, np.ceil(1.2 * sigma / (K - 1) / h)).astype(np.int64)
        self.problem.interval_substeps = per
        substeps = int(per.max())
        tr = self.scvx.trust_region if warm is None or self.replan_trust_region is None else self.replan_trust_region
        self.solver.settings = dataclasses.replace(
            self.scvx, rk4_substeps=substeps, max_iterations=max_iterations or self.scvx.max_iterations, trust_region=tr
        )
        result = self.solver.solve((X, U, sigma))
        t = np.linspace(0.0, result.sigma, K)
        return Plan(t=t, X=result.X, U=np.clip(result.U, 0.0, 1.0), result=result)
