"""The SCvx expert policy (``SCvxExpert``) and the analysis bound told the true wind (``TrueWindExpert``)."""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np

from agents.homing import HomingPolicy
from guidance.parafoil import ParafoilGuidanceSettings, Plan
from guidance.planner import ParafoilPlanner, PlanOptions
from guidance.scvx import SCvxSettings
from titan_physics.dispersions import dispersed_model
from titan_physics.dynamics import Model, integrate
from titan_physics.frames import enu_to_ned, ned_to_enu, quat_multiply
from titan_physics.layout import R_N, obs_to_state
from titan_physics.truth import NavigationSpec

from .estimation import WindEstimator
from .settings import ExpertSettings

logger = logging.getLogger(__name__)

#: The expert's guidance state after each ``predict``, what ``guidance_features`` returns (NED,
#: target origin): how far the flight is off its plan, what the plan has left and where it aims.
GUIDANCE_FEATURES = (
    "tracking_error_n",  # m: the state the expert flies from minus the plan's, at this time
    "tracking_error_e",
    "tracking_error_d",
    "tracking_error_vn",  # m/s
    "tracking_error_ve",
    "tracking_error_vd",
    "time_to_go",  # s: the plan's time left (0 without a plan)
    "aim_n",  # m: the plan's touchdown point (the target, or the best reachable point)
    "aim_e",
    "min_landing_error",  # 1 when the plan flies to the best reachable point, else 0
    "wind_n",  # m/s: the filter's wind estimate
    "wind_e",
)


class _Episode:
    """Per-environment state of the expert within one episode."""

    def __init__(self) -> None:
        self.t = 0.0
        self.plan: Plan | None = None
        self.plan_model = None  # the planner's model when ``plan`` was made
        self.plan_t0 = 0.0
        self.next_replan = math.inf
        self.gains: np.ndarray | None = None
        self.x = None  # the latest measured state (15,), NED
        self.u = None  # the command (2,) in [0, 1] flown over the latest step
        self.u_hist: list[np.ndarray] = []  # every command of the episode (observation latency)
        self.settings = None  # the expert's settings for this episode's navigation (flight_settings)
        self.observer = False  # whether the attitude comes from the design-model observer
        self.x_obs = None  # the observer's latest state (15,), NED
        self.wind: WindEstimator | None = None
        self.homing: HomingPolicy | None = None
        self.homing_steps = 0
        self.steps = 0
        self.x_flown = None  # the state (15,), NED, that the latest step's command was computed from
        self.stats = {
            "wind_replans": 0,
            "plans": 0,
            "plan_failures": 0,
            "planner_time": 0.0,
            "planner_time_max_s": 0.0,
            "target_reachable": True,
            "min_landing_error_plans": 0,
            "fell_back_to_min_landing_error": False,
            "fallback_law_steps": 0,
            "fallback_law_used": False,
            "stale_plans_dropped": 0,
            "budget_spent_plans": 0,
            "plan_times_s": [],
        }


class SCvxExpert:
    """Closed-loop SCvx guidance with SB3's ``predict`` interface (see the module docstring).

    ``env``: a TitanParafoil env (wrapped or not), read for the model parameters and the control
    step. ``predict`` takes one observation (15,) or a batch (k, 15) (one independent episode per
    row); a new episode starts when ``episode_start`` is true for it or after ``reset()``.
    ``last_episode_stats`` holds planner counts and times of the latest episode (row 0):
    ``plans``, ``wind_replans`` (re-plans for the first wind estimate), ``plan_failures`` (solves
    not flown), ``planner_time`` and ``planner_time_max_s`` [s], ``plan_times_s`` (every planner
    call's wall time [s], fallbacks included, in order); ``stale_plans_dropped`` (plans handed over
    to the homing law, ``stale_plan_limit``); ``budget_spent_plans`` (plan calls that ran out of
    ``plan_iteration_budget``); ``target_reachable`` (False once a plan of the
    episode found the target out of reach),
    ``min_landing_error_plans`` and ``fell_back_to_min_landing_error`` (plans flown to the best
    reachable point, ``guidance.planner``); ``fallback_law_steps`` and ``fallback_law_used``
    (control steps flown by the homing law, ``agents.homing``, because no usable plan existed);
    ``first_plan``: the episode's first plan (``converged`` by its SCvx test, ``usable``,
    ``iterations``, ``wall_s`` and ``solver_s`` [s] over its ``solves``, fallback solves included).
    Each episode flies ``flight_settings()``: the settings resolved against the env's navigation
    design data (``navigation_spec``: the nominal latency, and for a payload-mounted navigation the
    payload's measurement noise and the design-model attitude observer, ``payload_attitude``).
    Keyword ``overrides`` replace fields of ``settings`` (``ExpertSettings``), so that
    ``load_policy("expert", env, replan_interval=None)`` plans once per episode.
    """

    def __init__(
        self,
        env,
        settings: ExpertSettings | None = None,
        guidance: ParafoilGuidanceSettings | None = None,
        scvx: SCvxSettings | None = None,
        **overrides,
    ) -> None:
        self.env = env
        settings = settings or ExpertSettings()
        if overrides:  # e.g. load_policy("expert", env, replan_interval=None) for a cheap training prior
            allowed = {f.name for f in dataclasses.fields(ExpertSettings)}
            unknown = sorted(set(overrides) - allowed)
            if unknown:
                raise ValueError(f"SCvxExpert: unknown option(s) {unknown}; allowed: {sorted(allowed)}")
            settings = dataclasses.replace(settings, **overrides)
        self.settings = settings
        self._guidance = guidance
        self._scvx = scvx
        self._planner: ParafoilPlanner | None = None
        self._planner_key = None
        self._planner_gain = 1.0
        self._planner_m = np.ones(len(settings.identify))
        self._dp, self._dp_key = None, None  # _parameter_sensitivity's cache
        self._episodes: list[_Episode] = []
        self._fresh = True

    # -- SB3-style interface -------------------------------------------------------------------
    def reset(self) -> None:
        self._fresh = True

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        n = batch.shape[0]
        starts = np.ones(n, bool) if episode_start is None else np.broadcast_to(np.asarray(episode_start, bool), (n,))
        if len(self._episodes) != n:
            self._episodes = [_Episode() for _ in range(n)]
            self._fresh = True
        actions = np.empty((n, 2), np.float32)
        for i in range(n):
            new = self._fresh or bool(starts[i]) and (episode_start is not None)
            actions[i] = self._act(i, batch[i], new)
        self._fresh = False
        return (actions[0] if single else actions), state

    def guidance_features(self) -> np.ndarray:
        """(k, 12) float32, one row per row of the latest ``predict`` batch: its guidance state
        (``GUIDANCE_FEATURES``: tracking error against the plan flown, the plan's time to go, its
        aim point, whether it is a best-reachable fallback, the wind estimate), zeros but the wind
        while no plan flies. What a learned correction on top of the expert can observe of it."""
        if not self._episodes:
            raise RuntimeError("guidance_features() before the first predict()")
        rows = np.zeros((len(self._episodes), len(GUIDANCE_FEATURES)))
        for row, ep in zip(rows, self._episodes):
            row[10:12] = ep.wind.w[0:2]
            if ep.plan is None:
                continue
            plan, tp = ep.plan, ep.t - ep.plan_t0
            row[0:6] = (ep.x_flown - plan.state(min(tp, plan.t_f)))[0:6]
            row[6] = max(plan.t_f - tp, 0.0)
            row[7:9] = plan.X[-1, 0:2]
            row[9] = float(plan.fallback == "min_landing_error")
        return rows.astype(np.float32)

    @property
    def last_episode_stats(self) -> dict:
        if not self._episodes:
            return {}
        stats = dict(self._episodes[0].stats)
        stats["plan_times_s"] = list(stats["plan_times_s"])
        return stats

    # -- internals ---------------------------------------------------------------------------------
    def _base(self):
        env = self.env
        return env.unwrapped if hasattr(env, "unwrapped") else env

    def prepare(self) -> None:
        """Build every formulation the planner's calls can use before the first flight (see
        ``ParafoilPlanner.prepare``), from the env's nominal start in still air, on the planning
        model of a first plan; an evaluation worker calls it once, so that no in-flight plan time
        includes a build."""
        from titan_env.scenarios import NOMINAL_R0_ENU, NOMINAL_V0_ENU
        from titan_physics.frames import quat_from_euler

        x0 = np.zeros(15)
        x0[0:3], x0[3:6] = enu_to_ned(NOMINAL_R0_ENU), enu_to_ned(NOMINAL_V0_ENU)
        x0[6:10] = quat_from_euler(0.0, 0.0, math.atan2(x0[4], x0[3]))  # nose along the velocity
        self._get_planner().prepare(x0)

    def _get_planner(self) -> ParafoilPlanner:
        model = self._base().model
        key = model.p.tobytes()
        if self._planner is None or key != self._planner_key:
            trust = self.settings.replan_trust_region
            model = self._planning_model(1.0)
            self._planner = ParafoilPlanner(model, self._guidance, self._scvx, replan_trust_region=trust)
            self._planner_key = key
            self._planner_gain = 1.0
            self._planner_m = np.ones(len(self.settings.identify))
        return self._planner

    def _planning_model(self, gain: float, multipliers: dict | None = None) -> Model:
        """The model the planner plans on: the env's (nominal) model, with C_D0 raised by
        ``drag_margin`` and C_n,delta_a multiplied by the identified turn gain, or with the
        identified ``multipliers`` (``identify``) and the drag margin."""
        model = self._base().model
        m = self.settings.drag_margin
        if multipliers:
            k = dict(multipliers)
            k["CD0"] = k.get("CD0", 1.0) * (1 + m)
            return dispersed_model(model, k)
        if m == 0 and gain == 1.0:
            return model
        aero = dataclasses.replace(model.aero, CD0=model.aero.CD0 * (1 + m), Cn_da=model.aero.Cn_da * gain)
        return Model.build(model.vehicle, aero, model.atmosphere)

    def _parameter_sensitivity(self) -> np.ndarray:
        """d p / d multiplier (len(p), len(identify)) of the nominal model (exact: they enter p
        linearly), cached per model."""
        model = self._base().model
        key = (model.p.tobytes(), self.settings.identify)
        if self._dp_key != key:
            cols = [dispersed_model(model, {n: 2.0}).p - model.p for n in self.settings.identify]
            self._dp = np.column_stack(cols) if cols else np.zeros((model.p.size, 0))
            self._dp_key = key
        return self._dp

    def navigation(self) -> NavigationSpec:
        """The env's navigation design data (``navigation_spec``, a
        ``titan_physics.truth.NavigationSpec``); an env without one has a rigidly mounted
        navigation with no latency."""
        nav = getattr(self._base(), "navigation_spec", None)
        return nav if isinstance(nav, NavigationSpec) else NavigationSpec()

    def flight_settings(self) -> ExpertSettings:
        """The settings an episode flies with: ``settings`` resolved against the env's navigation
        design data (:meth:`navigation`): the nominal latency where ``observation_latency`` is
        None, and ``payload_measurement_std`` for a payload-mounted navigation."""
        s = self.settings
        nav = self.navigation()
        changes = {}
        if s.observation_latency is None:
            changes["observation_latency"] = nav.latency
        if nav.mounting == "payload" and s.payload_measurement_std is not None:
            changes["measurement_std"] = s.payload_measurement_std
        return dataclasses.replace(s, **changes)

    def _new_estimator(self, settings: ExpertSettings) -> WindEstimator:
        if not settings.identify:
            return WindEstimator(settings)
        return WindEstimator(settings, np.array(self._base().model.p, dtype=float), self._parameter_sensitivity())

    def _sync_turn_gain(self, planner: ParafoilPlanner, ep: _Episode) -> None:
        """Plan on the identified turn gain (or multipliers) once it has moved by
        ``turn_gain_replan_change``."""
        if self.settings.identify:
            m = ep.wind.m
            if np.max(np.abs(m - self._planner_m)) > self.settings.turn_gain_replan_change or (
                np.all(m == 1.0) and not np.all(self._planner_m == 1.0)
            ):
                planner.problem.model = self._planning_model(1.0, ep.wind.multipliers())
                self._planner_m = m.copy()
            return
        if not self.settings.identify_turn_gain:
            return
        k = ep.wind.k
        if abs(k - self._planner_gain) > self.settings.turn_gain_replan_change or (k == 1.0) != (
            self._planner_gain == 1.0
        ):
            planner.problem.model = self._planning_model(k)
            self._planner_gain = k

    @staticmethod
    def _solve(planner: ParafoilPlanner, ep: _Episode, x: np.ndarray, warm: bool, opts: PlanOptions):
        """(plan or None, usable): one planner call; a failed plan must not crash the flight."""
        try:
            plan = planner.plan(x, ep.wind.w, warm=ep.plan if warm else None, elapsed=ep.t - ep.plan_t0, options=opts)
            return plan, plan.usable
        except Exception as exc:
            logger.warning("SCvx expert: planning at t = %.1f s raised %r", ep.t, exc)
            return None, False

    def _plan(self, ep: _Episode, x: np.ndarray, warm: bool) -> None:
        planner = self._get_planner()
        self._sync_turn_gain(planner, ep)
        t0 = time.perf_counter()
        # a cold plan is tightened as its first re-plan will be (ramp from the re-plan time), so
        # that re-plan starts inside its own brake range; plan-once flights stay untightened
        opts = PlanOptions(
            max_iterations=self.settings.replan_iterations if warm else None,
            first_replan=None if warm else self.settings.replan_interval,
            iteration_budget=self.settings.plan_iteration_budget,
        )
        plan, ok = self._solve(planner, ep, x, warm, opts)
        if warm and not ok and self.settings.identify and ep.plan_model is not planner.problem.model:
            # the warm start was planned on another model (the estimate moved): plan afresh on this one
            ep.stats["identify_cold_replans"] = ep.stats.get("identify_cold_replans", 0) + 1
            cold = PlanOptions(
                first_replan=self.settings.replan_interval, iteration_budget=self.settings.plan_iteration_budget
            )
            plan, ok = self._solve(planner, ep, x, False, cold)
        dt = time.perf_counter() - t0
        ep.stats["plans"] += 1
        ep.stats["planner_time"] += dt
        ep.stats["planner_time_max_s"] = max(ep.stats["planner_time_max_s"], dt)
        ep.stats["plan_times_s"].append(round(dt, 6))
        if plan is not None and plan.budget_spent:
            ep.stats["budget_spent_plans"] += 1
        if self.settings.identify_turn_gain:
            ep.stats["turn_gain"] = ep.wind.k
        if self.settings.identify:
            ep.stats["identified"] = ep.wind.multipliers()
        if ep.stats["plans"] == 1:
            res = plan.result if plan is not None else None
            ep.stats["first_plan"] = {
                "converged": bool(res is not None and res.converged),
                "usable": bool(ok),
                "iterations": len(res.iterations) if res is not None else 0,
                "wall_s": dt,
                "solver_s": plan.solver_time_total_s if plan is not None else 0.0,
                "solves": plan.solves if plan is not None else 0,
            }
        if not ok:
            ep.stats["plan_failures"] += 1
            if ep.plan is not None and self._stale(ep):
                # every re-plan since the plan was due has failed: a stale plan is not flown to the
                # ground; the homing law flies until a cold plan succeeds
                ep.stats["stale_plans_dropped"] += 1
                logger.warning(
                    "SCvx expert: the plan of t = %.1f s is stale at t = %.1f s; the homing law flies", ep.plan_t0, ep.t
                )
                ep.plan, ep.gains = None, None
                ep.next_replan = ep.t + (self.settings.replan_interval or 3.0)
            elif ep.plan is not None:
                ep.next_replan = ep.t + self._interval(ep.plan.t_f - (ep.t - ep.plan_t0))
            else:  # flying the homing law: try a cold plan again after one re-plan interval
                ep.next_replan = ep.t + (self.settings.replan_interval or 3.0)
            why = plan.result.message if plan is not None else "it raised"
            if ep.plan is None:
                logger.warning("SCvx expert: no usable plan at t = %.1f s (%s); the homing law flies", ep.t, why)
            else:
                logger.warning("SCvx expert: plan at t = %.1f s failed (%s); keeping the last plan", ep.t, why)
            return
        if not plan.reachable:
            ep.stats["target_reachable"] = False
        if plan.fallback == "min_landing_error":
            ep.stats["min_landing_error_plans"] += 1
            ep.stats["fell_back_to_min_landing_error"] = True
        ep.plan, ep.plan_t0, ep.next_replan = plan, ep.t, ep.t + self._interval(plan.t_f)
        ep.plan_model = planner.problem.model
        ep.gains = self._lqr_gains(plan) if self.settings.lqr else None

    def _stale(self, ep: _Episode) -> bool:
        """Whether the flown plan is older than its re-plan interval plus ``stale_plan_limit``."""
        s = self.settings
        if s.replan_interval is None:  # plan-once flights have no re-plan to miss
            return False
        return ep.t - ep.plan_t0 > s.replan_interval + s.stale_plan_limit

    def _wind_changed(self, ep: _Episode) -> bool:
        """Whether the blind first plan's wind is off by more than ``wind_replan_change`` at the
        filter's ``wind_replan_updates``-th update (see ``ExpertSettings``)."""
        s = self.settings
        if s.replan_interval is None or s.wind_replan_change is None:  # plan-once flights stay plan-once
            return False
        if ep.steps != s.wind_replan_updates or ep.plan is None:
            return False
        if ep.plan.t_f - (ep.t - ep.plan_t0) <= s.min_time_to_go:
            return False
        assumed = ep.plan.spec.wind_N if ep.plan.spec is not None else np.zeros(3)
        return float(np.linalg.norm(ep.wind.w - assumed)) > s.wind_replan_change

    def _interval(self, time_to_go: float) -> float:
        s = self.settings
        if s.replan_interval is None:
            return math.inf
        return s.final_replan_interval if time_to_go < s.final_phase else s.replan_interval

    def _lqr_gains(self, plan: Plan) -> np.ndarray:
        """Discrete time-varying LQR gains (K-1, 2, 15) on the plan's node-to-node linearisation."""
        pr = self._planner.problem
        # FOH discretization (compiled); with u_k = u_k+1 it is the ZOH model: B = Bm + Bp.
        d = pr.discretize(
            plan.X,
            plan.U,
            plan.t_f,
            hold="foh",
            free_final_time=False,
            substeps=plan.substeps,
            spec=plan.spec,
        )
        Q = np.diag([1.0 / 25] * 3 + [1.0] * 3 + [0.0] * 4 + [1.0] * 3 + [0.0] * 2)
        R = np.eye(2) * 4.0
        P = Q.copy()
        n = d.A.shape[0]
        gains = np.empty((n, 2, 15))
        for k in range(n - 1, -1, -1):
            A, B = d.A[k], d.Bm[k] + d.Bp[k]
            G = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
            gains[k] = G
            P = Q + A.T @ P @ (A - B @ G)
            P = 0.5 * (P + P.T)
        return gains

    def _estimate_wind(self, ep: _Episode, x: np.ndarray, base, dt: float, nsub: int, first: bool) -> None:
        """Update ``ep.wind.w`` from the new observed state x (the Kalman filter; none at the start).

        With an observation latency of k steps, x was measured k steps ago: the filter pairs it with
        the previous measurement and the command flown between the two (none while the navigation
        still repeats the release state)."""
        if first:
            return
        k = self._latency_steps(ep, dt)
        if k == 0:
            ep.wind.update(ep.x, ep.u, x, base.model.p, dt, nsub)
        elif len(ep.u_hist) > k:
            ep.wind.update(ep.x, ep.u_hist[-(k + 1)], x, base.model.p, dt, nsub)

    @staticmethod
    def _latency_steps(ep: _Episode, dt: float) -> int:
        return int(round(ep.settings.observation_latency / dt))

    def _current_state(self, ep: _Episode, x: np.ndarray, base, dt: float, nsub: int) -> np.ndarray:
        """The state now: the measured x predicted forward over the observation latency with the
        commands flown since it was measured, on the filter's model and wind (x itself without)."""
        k = self._latency_steps(ep, dt)
        if k == 0 or not ep.u_hist:
            return x
        p = ep.wind.model_p(base.model.p)
        for u in ep.u_hist[-min(k, len(ep.u_hist)) :]:
            xn, _, _, finite = integrate(x, u, ep.wind.w, p, dt, nsub)
            if not finite:
                return x
            x = xn
        return x

    def _measured_state(self, i: int, obs: np.ndarray) -> np.ndarray:
        """The measured 15-state of row i's observation (the analysis bounds replace parts of it)."""
        return obs_to_state(obs)

    def _observe(self, ep: _Episode, x: np.ndarray, base, dt: float, nsub: int) -> np.ndarray:
        """The measured state x with the design-model observer's attitude and rates
        (``payload_attitude="observer"``): the observer's last state propagated over one step with
        the command flown then (the one paired with the measurement under latency) on the filter's
        model and wind, turned about the vertical by ``heading_gain`` of the heading difference
        between the measured air velocity and its own; its position, velocity and brakes are the
        measurement's. While the navigation still repeats the release state, the measurement."""
        k = self._latency_steps(ep, dt)
        if ep.x_obs is None or len(ep.u_hist) <= k:
            ep.x_obs = np.array(x, dtype=np.float64)
            return ep.x_obs
        u = ep.u_hist[-(k + 1)]
        xn, _, _, finite = integrate(ep.x_obs, u, ep.wind.w, ep.wind.model_p(base.model.p), dt, nsub)
        if not finite:
            logger.warning(
                "SCvx expert: the attitude observer diverged at t = %.1f s; restarted from the measurement", ep.t
            )
            ep.x_obs = np.array(x, dtype=np.float64)
            return ep.x_obs
        va_meas, va_obs = x[3:6] - ep.wind.w, xn[3:6] - ep.wind.w
        d = math.atan2(va_meas[1], va_meas[0]) - math.atan2(va_obs[1], va_obs[0])
        half = 0.5 * ep.settings.heading_gain * ((d + math.pi) % (2.0 * math.pi) - math.pi)
        q = quat_multiply(np.array([math.cos(half), 0.0, 0.0, math.sin(half)]), xn[6:10])
        out = np.array(x, dtype=np.float64)
        out[6:10], out[10:13] = q / np.linalg.norm(q), xn[10:13]
        ep.x_obs = out
        return out

    def _act(self, i: int, obs: np.ndarray, new: bool) -> np.ndarray:
        ep = self._episodes[i]
        base = self._base()
        dt, nsub = base.config.integrator.dt, base.config.integrator.substeps
        x_meas = self._measured_state(i, obs)
        s = self.settings
        if new:
            ep.__init__()
            ep.settings = self.flight_settings()
            ep.observer = self.navigation().mounting == "payload" and ep.settings.payload_attitude == "observer"
            ep.wind = self._new_estimator(ep.settings)
        if ep.observer:
            x_meas = self._observe(ep, x_meas, base, dt, nsub)
        if new:
            self._estimate_wind(ep, x_meas, base, dt, nsub, first=True)
            x = x_meas
            self._plan(ep, x, warm=False)
        else:
            self._estimate_wind(ep, x_meas, base, dt, nsub, first=False)
            x = self._current_state(ep, x_meas, base, dt, nsub)
            ep.t += dt
            ep.steps += 1
            if self._wind_changed(ep):
                ep.stats["wind_replans"] += 1
                self._plan(ep, x, warm=True)
            elif ep.t >= ep.next_replan - 1e-9:
                if ep.plan is None:
                    self._plan(ep, x, warm=False)
                elif ep.plan.t_f - (ep.t - ep.plan_t0) > s.min_time_to_go:
                    self._plan(ep, x, warm=True)
        ep.x_flown = x
        if ep.plan is None:
            return self._homing_action(i, ep, obs, new, x_meas)
        plan = ep.plan
        tp = ep.t - ep.plan_t0
        u = plan.control(tp + 0.5 * dt)
        if ep.gains is not None and tp < plan.t_f:
            k = min(int(tp / plan.t_f * (len(plan.t) - 1)), len(ep.gains) - 1)
            dx = x - plan.state(tp)
            u = u - ep.gains[k] @ dx
        u = np.clip(u, 0.0, 1.0)
        ep.x, ep.u = x_meas, u
        ep.u_hist.append(u)
        return (2.0 * u - 1.0).astype(np.float32)

    def _homing_action(self, i: int, ep: _Episode, obs: np.ndarray, new: bool, x_meas: np.ndarray) -> np.ndarray:
        """The documented fallback law: the homing law (``agents.homing``) flies while no usable
        plan exists; counted in ``last_episode_stats``."""
        if ep.homing is None:
            ep.homing = HomingPolicy(self.env)
        a, _ = ep.homing.predict(obs[None, :15], episode_start=np.array([ep.homing_steps == 0]))
        a = np.asarray(a, dtype=np.float32).reshape(-1, 2)[0]
        ep.homing_steps += 1
        ep.stats["fallback_law_steps"] = ep.homing_steps
        ep.stats["fallback_law_used"] = True
        ep.x, ep.u = x_meas, (a.astype(np.float64) + 1.0) / 2.0
        ep.u_hist.append(ep.u)
        return a


def simulator_env(env, who: str, what: str):
    """The TitanParafoil env under ``env`` (itself or ``env.unwrapped``), for the analysis bounds that
    read the simulator's truth; ValueError naming ``who`` and ``what`` otherwise."""
    from titan_env.env import TitanParafoilEnv

    base = env.unwrapped if hasattr(env, "unwrapped") else env
    if not isinstance(base, TitanParafoilEnv):
        raise ValueError(
            f"{who}: env {env!r} has no simulator {what} to read; allowed: a TitanParafoil env (or a wrapper of one)"
        )
    return base


class TrueWindExpert(SCvxExpert):
    """The SCvx expert told the simulator's current wind instead of estimating it: an analysis
    bound, **not a policy to deploy** (it reads hidden state; ``load_policy("expert-true-wind", env)``).

    Everything else is the expert's: the same plans, re-plans and tracking, each plan assuming the
    wind of its start time for the rest of the flight (no shear, no gust forecast). The gap between
    the two on the same seeds is the part of the expert's miss that comes from its estimate of the
    current wind. Measured on the paper's 13 cells x 20 seeds in titan wind it is none (paired
    +0.15 m [-0.05, 0.35], ``docs/guidance.md``): the remaining miss comes from the
    wind still to come. ``env`` must be the TitanParafoil env itself or a wrapper of it; the wind is
    read through the env's documented accessors (``current_wind_enu``: ``wind_model``, ``time``,
    ``state``), never its private attributes.
    """

    def __init__(self, env, *args, **kwargs) -> None:
        simulator_env(env, "TrueWindExpert", "wind")
        super().__init__(env, *args, **kwargs)

    def _estimate_wind(self, ep: _Episode, x: np.ndarray, base, dt: float, nsub: int, first: bool) -> None:
        ep.wind.w = enu_to_ned(current_wind_enu(base))  # NED, as the filter's estimate


def current_wind_enu(env) -> np.ndarray:
    """The simulator's wind (3,) [m/s], ENU, at its current time and position, read through the
    env's documented accessors (``wind_model``, ``time``, ``state``): the value the env applies
    over the coming step. Calling the model at the env's own last call time and position returns
    that value without advancing a random model (``TitanWind`` advances its gusts only when t
    grows)."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    return np.asarray(base.wind_model.velocity(base.time, ned_to_enu(base.state[R_N])), dtype=float)
