"""What one solve of the parafoil problem assumes and what the planner returns: ``SolveSpec`` (the
state, wind, aim point and options of a solve), ``Plan`` (a solved plan and its commands) and
``propagate`` (a plan's commands flown open loop on the nonlinear dynamics). Re-exported by
``guidance.parafoil``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from titan_physics.dynamics import Model
from titan_physics.layout import STATE_DIM, Q
from titan_physics.validation import check_range

from .parafoil_kernels import fly_commands
from .scvx_types import SCvxResult, SolveStatus

LANDINGS = ("target", "min_error")


def interp_rows(t: np.ndarray, T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``np.interp(t, T, X[:, i])`` for every column i at once (T (N,) increasing, X (N, n), t (M,)
    -> (M, n)), by numpy's own arithmetic (held at the ends; at a node its value; between nodes
    slope * (t - T_j) + X_j), so the numbers are np.interp's."""
    t = np.asarray(t, dtype=float)
    j = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2)
    slope = (X[j + 1] - X[j]) / (T[j + 1] - T[j])[:, None]
    out = slope * (t - T[j])[:, None] + X[j]
    at_node = t == T[j]
    out[at_node] = X[j[at_node]]
    out[t <= T[0]] = X[0]
    out[t >= T[-1]] = X[-1]
    return out


def resample(T: np.ndarray, X: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of a state history X (N, n) at times t, quaternion renormalised."""
    out = interp_rows(np.atleast_1d(t), np.asarray(T, dtype=float), np.asarray(X, dtype=float))
    out[:, Q] /= np.linalg.norm(out[:, Q], axis=1, keepdims=True)
    return out


@dataclass(frozen=True, eq=False)
class SolveSpec:
    """Everything one solve of :class:`ParafoilProblem` assumes, as one immutable value (the
    planner builds a new one per solve instead of mutating the problem).

    x0 (15,): the current state; wind_N (3,): the wind estimate the plan assumes, NED [m/s].
    tightened: whether the brake range is tightened by ``settings.brake_margin``; tighten_from:
        plan time [s] at which the tightening ramp starts (see ``ParafoilGuidanceSettings``).
    interval_substeps (K-1,): RK4 substeps of each interval; None: the engine's single count.
    target_N (2,): the aim point (north, east) [m], the target (origin) unless the planner flies
        to the best reachable point; landing: "target" (the full cost) or "min_error" (the
        minimum-landing-error problem: the miss and the effort only).
    """

    x0: np.ndarray = field(default_factory=lambda: np.zeros(STATE_DIM))
    wind_N: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tightened: bool = False
    tighten_from: float = 0.0
    interval_substeps: np.ndarray | None = None
    target_N: np.ndarray = field(default_factory=lambda: np.zeros(2))
    landing: str = "target"

    def __post_init__(self) -> None:
        for name, n in (("x0", STATE_DIM), ("wind_N", 3), ("target_N", 2)):
            v = np.array(getattr(self, name), dtype=float)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueError(f"SolveSpec.{name} = {getattr(self, name)!r}; allowed: a finite ({n},) array")
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        if self.landing not in LANDINGS:
            raise ValueError(f"SolveSpec.landing = {self.landing!r}; allowed: {LANDINGS}")
        check_range(self, "tighten_from", 0.0, 1e5)


@dataclass(frozen=True)
class Plan:
    """A solved plan: node times t (K,) [s from the plan's start], states X (K, 15), commands
    U (K, 2) (first-order hold between nodes), the SCvx result; ``spec``, ``substeps``: what it
    was solved with; ``reachable``: the planner's finding that the target can be reached (the
    touchdown within ``reach_tolerance``; a warm re-plan within ``replan_fallback_miss`` keeps
    its warm start's finding); ``fallback``: "none", or "min_landing_error" when it flies to the
    best reachable point (``ParafoilPlanner.plan``); ``solves``, ``solver_time_total_s``: the
    planner's SCvx solves for it and their Clarabel time; ``budget_spent``: the plan call ran out
    of its iteration budget (``PlanOptions.iteration_budget``) and this is the best of its solves."""

    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    result: SCvxResult
    spec: SolveSpec | None = None
    substeps: int = 8
    reachable: bool = True
    fallback: str = "none"
    solves: int = 1
    solver_time_total_s: float = 0.0
    budget_spent: bool = False

    @property
    def usable(self) -> bool:
        """Whether the plan may be flown: the solve did not fail, its commands are finite and its
        virtual control is negligible (||nu||_1 < 1e-6, dynamically feasible)."""
        rec = self.result.iterations[-1] if self.result.iterations else None
        return (
            self.result.status is not SolveStatus.FAILED
            and bool(np.all(np.isfinite(self.U)))
            and rec is not None
            and rec.virtual_control_norm < 1e-6
        )

    @property
    def planned_miss(self) -> float:
        """Horizontal distance [m] of the plan's own touchdown from the target (the origin)."""
        return float(np.hypot(*self.X[-1, 0:2]))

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
    the environment does; one compiled call, ``guidance.parafoil_kernels.fly_commands``). Returns
    (times (N,), states (N, 15)), ending at touchdown."""
    x = np.ascontiguousarray(x0, dtype=float)
    w = np.ascontiguousarray(wind_N, dtype=float)
    U = np.ascontiguousarray(plan.U, dtype=float)
    steps = int(plan.t_f / dt) + 200
    return fly_commands(x, np.ascontiguousarray(plan.t, dtype=float), U, w, model.p, float(dt), int(substeps), steps)
