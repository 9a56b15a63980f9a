"""TitanParafoil-v0: the paper's 6DoF parafoil-payload landing on Titan as a Gymnasium environment."""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from titan_physics import dispersions as disp
from titan_physics import truth as truths
from titan_physics.batch import (
    FALSE_GROUND,
    NON_FINITE,
    OK,
    OUTSIDE_BOUNDS,
    PROBLEMS,
    ZERO_DIVISION,
    env_step,
    env_step_constants,
    env_step_titan,
    inside_bounds,
)
from titan_physics.frames import ned_to_enu
from titan_physics.layout import (
    OBS_BASE_DIM,
    OBS_BRAKES,
    OBS_WIND,
    OBS_WIND_DIM,
    R_N,
    V_N,
    state_to_obs,
)
from titan_physics.model import Model
from titan_physics.wind import TITAN_DONE, TitanWind, WindModel, make_wind, wind_sample

from .actions import as_action
from .config import PARAMETER_GROUPS, START_MODES, EnvConfig, RandomStart, RewardWeights  # noqa: F401
from .sensors import ObservationChannel, add_navigation_noise
from .start import check_start_airspeed, initial_state, model_for

_POSITION_BOUND = 1e5  # [m], observation bound of each position component
_RATE_BOUND = 1e3  # [m/s], [rad/s], observation bound of each velocity and body-rate component
TOUCHDOWN_TOLERANCE = 1e-6  # [m], |altitude| of a touchdown state (the root-find converges to 1e-10)
_KERNEL_ACTION_DTYPES = frozenset((np.dtype(np.float32), np.dtype(np.float64)))  # env_step takes them as given


class NumericalError(RuntimeError):
    """The simulated state became non-finite; the message carries the time and the last state."""


def upwind_heading_error(x: np.ndarray, w_enu: np.ndarray) -> float:
    """Angle [rad] between the ground track of state ``x`` (15,) and the upwind direction of the wind
    ``w_enu`` (3,) [m/s]; NaN in still air or without horizontal motion."""
    v_e, v_n = x[4], x[3]
    if math.hypot(w_enu[0], w_enu[1]) > 1e-9 and math.hypot(v_e, v_n) > 1e-9:
        track = math.atan2(v_e, v_n)
        upwind = math.atan2(-w_enu[0], -w_enu[1])
        return abs((track - upwind + math.pi) % (2 * math.pi) - math.pi)
    return float("nan")


def touchdown_info(x: np.ndarray, miss: float, speed: float, effort: float, w_enu: np.ndarray) -> dict:
    """The touchdown keys of ``info`` (the single and the vector env's): of the touchdown state x (15,),
    its miss [m] and speed [m/s], the episode's control effort [s] and the wind w_enu (3,) [m/s] ENU."""
    return {
        "miss_distance": miss,
        "touchdown_speed": speed,
        "control_effort": effort,
        "wind_enu": np.array(w_enu),
        "upwind_heading_error": upwind_heading_error(x, w_enu),
    }


@dataclass(frozen=True)
class EpisodeState:
    """An episode of the single env in flight, as ``TitanParafoilEnv.episode_state`` describes it: what a
    batched copy needs to continue it exactly (``titan_env.vector``). Arrays are copies; the wind model
    and the generator are the env's own objects (a batched copy continues their streams).

    config: the episode's ``EnvConfig`` (the reset's options applied); x: (15,) state, NED/FRD
    (``titan_physics.layout``); t: time [s]; effort: control effort so far, integral of
    delta_s^2 + delta_a^2 dt [s]; wind_enu: (3,) the wind held over the next step [m/s], ENU;
    model: the model the simulator flies (``true_model``); wind: the wind model (the hidden truth);
    wind_estimate_rng: the generator of the wind estimate's noise (observation entries 15-16);
    navigation_noise: whether navigation noise is added to the observation (``Dispersions.nav_*``);
    plant: the truth model's ``titan_physics.truth.TruthPlant`` (its truth state ``plant.x``), None when
    the design model flies; channel: its ``titan_env.sensors.ObservationChannel`` (the env's own objects;
    a batched copy continues the channel's state and generator), None likewise.
    """

    config: EnvConfig
    x: np.ndarray
    t: float
    effort: float
    wind_enu: np.ndarray
    model: Model
    wind: WindModel
    wind_estimate_rng: np.random.Generator
    navigation_noise: bool
    plant: truths.TruthPlant | None = None
    channel: ObservationChannel | None = None


class TitanParafoilEnv(gym.Env):
    """Guided parafoil-payload landing on Titan (6DoF, paper: Mazouz et al. 2021 as replicated by
    Ganganath).

    The vehicle starts at ``r0`` (nominal [9, -7, 183] m, East North Up, target at the origin) with
    velocity ``v0`` (nominal [9, 0, -8] m/s) and must touch down on the target. The dynamics are
    the rigid-body eqs. 1-8 with the canopy and payload aerodynamics of eqs. 9-23 (Tables 1-2),
    mass properties of eqs. 24-25 and the Lissaman-Brown apparent mass (docs/model.md).

    ## Action space
    ``Box(-1, 1, (2,), float32)``:

    ===== ============================== =======================================
    index meaning                        mapping
    ===== ============================== =======================================
    0     left brake command             -1 fully released, +1 fully pulled
    1     right brake command            delta = (a + 1) / 2 in [0, 1]
    ===== ============================== =======================================

    Each brake follows its command through a first-order lag (``vehicle.brake_time_constant``,
    0.3 s). delta_s = (delta_r + delta_l)/2 and delta_a = delta_r - delta_l (eqs. 9-10). Values
    outside [-1, 1] are clipped. Any array-like of 2 real numbers is accepted (shape (2,), (1, 2) or
    (2, 1)); NaN or inf, another size, and anything not real (strings, complex numbers, booleans,
    dicts, None) raise ``ValueError``.

    ## Observation space
    ``Box(float32)`` of shape (15,), or (17,) with ``wind_estimate_noise`` set:

    ===== ========================================= ====== ===================
    index meaning                                   unit   frame
    ===== ========================================= ====== ===================
    0-2   position of the centre of mass            m      ENU, target origin
    3-5   inertial (ground-relative) velocity       m/s    ENU
    6-9   attitude quaternion, scalar first         -      body FRD -> NED
    10-12 angular velocity (p, q, r)                rad/s  body FRD
    13-14 actual brake deflections delta_l, delta_r -      [0, 1]
    15-16 noisy wind estimate (East, North), opt.   m/s    ENU
    ===== ========================================= ====== ===================

    The identity quaternion is level flight heading North. The wind is not observed unless
    ``wind_estimate_noise`` (a standard deviation [m/s]) is given; then entries 15-16 hold the true
    horizontal wind plus Gaussian noise of that size, redrawn every step.

    ## Reward
    Every step: ``-w_u (delta_s^2 + delta_a^2) dt`` on the commanded brakes. At touchdown, in
    addition: ``-w_miss * miss_distance - w_speed * touchdown_speed``. Defaults (``RewardWeights``):
    w_u = 0.01 1/s, w_miss = 1 1/m, w_speed = 0.1 s/m. ``reward=RewardWeights(...)`` or a mapping
    of some of its fields (``reward={"touchdown_speed": 2.0}``) changes them; so do mappings for the
    other parameter groups (``vehicle``, ``aero``, ``atmosphere``, ``integrator``, ``random_start``).

    ## Starting state
    The base start is ``r0`` as given (ENU), else r0 = r0_scale * [9, -7, 183] m; likewise ``v0``,
    else v0 = v0_scale * [9, 0, -8] m/s. ``start="nominal"`` starts there. ``start="random"`` (the
    training distribution, ``RandomStart``) multiplies the base position and velocity by two random
    scales (0.75-1.25) and rotates both about the target by a random azimuth (within 15 deg).
    Attitude level, heading along the horizontal velocity, omega = 0, brakes released.

    ## Envelope
    Starts must lie inside the envelope the simulator is valid in (``titan_env.start``), with the
    random start's largest scale counted:

    ========================= ===================================================================
    quantity                  allowed
    ========================= ===================================================================
    altitude                  (0, 1e4] m
    horizontal distance       <= 1e4 m from the target
    start airspeed |v0 - w|   [0.5, 40] m/s at the defaults; the upper bound is
                              1 m / h * 5.43 kg/m^3 / rho_surface with h = dt / substeps the RK4
                              substep (fixed-step RK4 fails first at 1.25-1.5 m / h,
                              ``python benchmarks/fuzz.py --envelope``)
    ========================= ===================================================================

    Position and ground speed are checked by ``gym.make`` and ``reset(options=...)``, the airspeed
    (which needs the episode's wind) by ``reset``; outside, they raise ``ValueError`` naming the
    envelope. Inside it, the observation stays within ``observation_space``.

    ## Episode end
    ``terminated`` at touchdown: the state reaches altitude 0 (found within the RK4 substep to
    1e-10 m; observation and info agree, info's altitude is exactly 0). ``truncated`` when the
    simulated time reaches ``max_time`` (200 s). After either, ``step`` raises ``RuntimeError``
    until ``reset()`` is called. If the integration diverges (a non-finite state, a state outside
    the observation bounds, or a ground crossing the root-find cannot confirm; possible only when a
    wind drives the flight out of the envelope mid-episode), ``step`` raises ``NumericalError``
    instead of reporting a touchdown.

    ## Info
    Always: ``position_enu`` (3,) [m], ``velocity_enu`` (3,) [m/s], ``time`` [s]. At touchdown also:
    ``miss_distance`` [m] (horizontal), ``touchdown_speed`` [m/s], ``control_effort``
    (integral of delta_s^2 + delta_a^2 dt [s]), ``wind_enu`` (3,) [m/s] and
    ``upwind_heading_error`` [rad] (angle between the ground track and the upwind direction;
    NaN in still air). With dispersions, at reset also ``dispersion``: {parameter: multiplier}. With a
    truth model other than ``"rigid"``, at reset also ``truth``: the episode's drawn structural
    parameters (``body``, ``twist_stiffness`` [N m/rad], ``brake_time_constant`` [s], ``rate_limit``
    [1/s], ``dead_band``, ``asymmetry``, ``latency`` [s]).

    ## Options
    Keywords of ``gym.make`` and of ``reset(options=...)``: the fields of ``EnvConfig``
    (``wind`` = "none" | "constant" | "shear" | "titan" | a wind model object, ``r0_scale``,
    ``v0_scale``, ``r0``, ``v0``, ``start``, ``vehicle``, ``aero``, ``atmosphere``, ``integrator``,
    ``reward``, ``max_time``, ``wind_estimate_noise``, ``dispersions`` = "none" | "titan" | a ``Dispersions``:
    per-episode multipliers of the aero coefficients, mass, inertia, canopy area, density and wind drawn
    after the start and wind, docs/model.md "Dispersions"; the simulator flies ``true_model``, not ``model``),
    ``truth`` = "rigid" | "multibody" | "structural" | "structural-nav" | a ``titan_physics.truth.TruthModel``:
    the model the simulator flies (docs/model.md "Truth models"; the default "rigid" is the design model
    itself). With another truth the observation is the navigation solution of the payload's reference
    point, latency and noise included; its structural parameters are drawn per episode after everything
    else, so a seed keeps its start, wind and dispersion; it composes with ``dispersions``.
    ``options`` is None or a dict (per-episode values; they do not persist). Unknown names, values of
    the wrong type (strings for numbers, complex numbers, vectors of the wrong shape) or out of range
    raise ``ValueError``. A wind model object needs ``reset(rng)`` and ``velocity(t, r_enu)``; each
    velocity it returns must be a finite real 3-vector [m/s] ENU, else ``step``/``reset`` raise
    ``ValueError`` naming the model.

    ## Version history
    * v0: initial release.
    * v0, reliability revision: the envelope above is enforced, malformed actions,
      options and wind samples raise ``ValueError``, stepping an ended episode raises, divergence
      raises ``NumericalError`` (it used to end as a false touchdown), and ``start="random"``
      multiplies the user's scales (it used to ignore r0_scale/v0_scale). Every accepted
      configuration gives the same episodes as before, except ``start="random"`` with r0_scale or
      v0_scale != 1.
    * v0, dispersions: ``dispersions``, ``info["dispersion"]``, ``true_model``. With
      ``dispersions="none"`` (the default) every episode is the same as before, bit for bit.
    * v0, truth models: ``truth``, ``info["truth"]``, ``truth_state``. With ``truth="rigid"`` (the
      default) every episode is the same as before, bit for bit.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}; allowed: None or {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.config = EnvConfig.from_kwargs(None, **kwargs)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        n = OBS_BASE_DIM + (OBS_WIND_DIM if self.config.wind_estimate_noise is not None else 0)
        # Finite physical bounds, far beyond anything a flight reaches.
        high = np.array(
            [_POSITION_BOUND] * 3
            + [_RATE_BOUND] * 3
            + [1.0] * 4
            + [_RATE_BOUND] * 3
            + [1.0] * 2
            + [1e3] * (n - OBS_BASE_DIM),
            dtype=np.float32,
        )
        low = -high
        low[OBS_BRAKES], high[OBS_BRAKES] = 0.0, 1.0
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._bounds = np.stack([low[:OBS_BASE_DIM], high[:OBS_BASE_DIM]]).astype(np.float64)
        self._obs_dim = n
        self._episode = self.config
        self._bind(self.config)
        self._x = None
        self._ended: str | None = None
        self._renderer = None

    # -- configuration -------------------------------------------------------------------------

    def _bind(self, cfg: EnvConfig) -> None:
        model = model_for(cfg.vehicle, cfg.aero, cfg.atmosphere)
        self.model = model
        self._p = model.p
        self._dt = cfg.integrator.dt
        self._nsub = cfg.integrator.substeps
        self._wind: WindModel = make_wind(cfg.wind) if isinstance(cfg.wind, str) else cfg.wind
        self._w = cfg.reward
        self._effort_weight = float(cfg.reward.control_effort)  # a Python float: the reward's type
        self._time_limit = cfg.max_time - 1e-9  # [s], the truncation time, floating-point slack allowed
        self.true_model = model  # the model the simulator flies; reset() replaces it when dispersed
        self._spreads, self._dispersion = disp.resolve(cfg.dispersions), disp.nominal_multipliers()
        self.truth, self._plant, self._channel = truths.resolve(cfg.truth), None, None  # the design model flies

    def _episode_config(self, options) -> EnvConfig:
        if options is None:
            return self.config
        if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
            raise ValueError(f"options = {options!r}; allowed: None or a dict of EnvConfig fields by name")
        cfg = EnvConfig.from_kwargs(self.config, **options) if options else self.config
        if (cfg.wind_estimate_noise is None) != (self.config.wind_estimate_noise is None):
            raise ValueError(
                "options['wind_estimate_noise'] cannot switch the wind estimate on or off per "
                "episode (it changes the observation space); set it in gym.make"
            )
        return cfg

    # -- gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._x = None  # a reset that raises leaves no episode to step
        cfg = self._episode_config(options)
        self._episode = cfg
        self._bind(cfg)
        rng = self.np_random
        x, r0, v0 = initial_state(cfg, rng)
        # Separate streams for the wind and the observation noise, both from the env's RNG.
        wind_seed, noise_seed = rng.integers(0, 2**63 - 1, size=2)
        self._wind.reset(np.random.default_rng(int(wind_seed)))
        self._noise_rng = np.random.default_rng(int(noise_seed))
        if self._spreads.active:  # one more draw, after the others: the start and wind stay the same seed's
            self._nav_rng = rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
            self._dispersion, self.true_model, self._wind = disp.episode(self._spreads, self.model, self._wind, rng)
            self._p = self.true_model.p
        if not self.truth.is_design:  # a truth model of its own: one more draw, after all the others
            if not self._spreads.active:  # the dispersions' draw, skipped: a seed's structural parameters
                self.np_random.integers(0, 2**63 - 1)  # are the same with and without dispersions
            truth_rng = np.random.default_rng(int(self.np_random.integers(0, 2**63 - 1)))
            self._plant = truths.TruthPlant(truths.draw(self.truth, truth_rng), self.true_model)
            x = self._plant.start(x)
            self._channel = ObservationChannel(self._plant.truth.sensors, self._dt, truth_rng)
        # a TitanWind's realisation, for env_step_titan to sample it in the step's compiled call
        self._titan_wind = self._wind.compiled_state() if type(self._wind) is TitanWind else None
        self._step_constants = env_step_constants(self._p, self._dt, self._nsub, self._bounds, TOUCHDOWN_TOLERANCE)
        # whether a step's observation gets more than the compiled core's entries
        self._obs_extras = (
            cfg.wind_estimate_noise is not None or self._spreads.navigation_noise or self._channel is not None
        )
        self._cur_wind = wind_sample(self._wind, 0.0, r0)
        check_start_airspeed(cfg, v0, self._cur_wind)
        self._t = 0.0
        self._effort = 0.0
        self._ended = None
        self._x = x
        if self.render_mode is not None:
            self._history = [(0.0, x.copy())]
        info = self._info() | ({"dispersion": dict(self._dispersion)} if self._spreads.active else {})
        return self._obs(), info | ({"truth": self._plant.info()} if self._plant is not None else {})

    def step(self, action):
        if self._ended is not None or self._x is None:
            raise RuntimeError(
                "call reset() before step()"
                if self._x is None
                else f"the episode has ended ({self._ended} at t = {self._t:.3f} s); call reset() first"
            )
        if self._plant is None:  # the design model flies: one compiled call, the state advanced in place
            if type(action) is np.ndarray and action.shape == (2,) and action.dtype in _KERNEL_ACTION_DTYPES:
                a = action  # checked for NaN and inf in the compiled call
            else:
                a = as_action(action)
            self._ended = "stopped by an error"  # until this step completes
            x_new, empty = self._x, np.empty
            obs, r_enu, v_enu = empty(self._obs_dim, np.float32), empty(3), empty(3)
            w_next, wind = None, None
            try:
                if self._titan_wind is None:
                    elapsed, touched, status, effort = env_step(
                        x_new, a, self._cur_wind, self._step_constants, obs, r_enu, v_enu
                    )
                else:  # the next step's wind in the same call (as wind_sample below samples it)
                    w_next = empty(3)
                    elapsed, touched, status, effort, wind = env_step_titan(
                        x_new, a, self._cur_wind, self._step_constants, obs, r_enu, v_enu, self._t, w_next,
                        self._titan_wind,
                    )  # fmt: skip
            except ZeroDivisionError:
                status, elapsed = ZERO_DIVISION, 0.0
            if status != OK:
                self._refuse(action, status, elapsed, r_enu)
            if wind != TITAN_DONE:
                w_next = None
        else:
            a = as_action(action)
            self._ended = "stopped by an error"  # until this step completes
            obs = np.empty(self.observation_space.shape, dtype=np.float32)
            x_new, elapsed, touched, effort = self._advance(a, obs)
            r_enu, v_enu = ned_to_enu(x_new[R_N]), ned_to_enu(x_new[V_N])
            if touched:
                r_enu[2] = 0.0
            w_next = None
        self._x = x_new
        self._t += elapsed
        self._effort += effort
        reward = -self._effort_weight * effort
        if not touched:
            self._cur_wind = w_next if w_next is not None else wind_sample(self._wind, self._t, r_enu)
        info = {"position_enu": r_enu, "velocity_enu": v_enu, "time": self._t}
        if touched:
            miss = math.hypot(r_enu[0], r_enu[1])
            speed = math.sqrt(x_new[3] ** 2 + x_new[4] ** 2 + x_new[5] ** 2)
            reward = float(reward - (self._w.miss * miss + self._w.touchdown_speed * speed))
            info.update(touchdown_info(x_new, miss, speed, self._effort, self._cur_wind))
        if self._obs_extras:
            if self._episode.wind_estimate_noise is not None:
                obs[OBS_WIND] = self._wind_estimate()
            if self._spreads.navigation_noise:
                add_navigation_noise(obs, self._spreads, self._nav_rng)
            if self._channel is not None:
                obs = self._channel(obs)
        truncated = (not touched) and self._t >= self._time_limit
        self._ended = "terminated" if touched else ("truncated" if truncated else None)
        if self.render_mode is not None:
            self._history.append((self._t, x_new.copy()))
            if self.render_mode == "human":
                self.render()
        return obs, reward, touched, truncated, info

    def _refuse(self, action, status: int, elapsed: float, r_enu: np.ndarray):
        """Raise for a design-model step that ``env_step`` refused with ``status``: ValueError for a NaN or
        inf action (the episode goes on), else NumericalError (``r_enu``: the diverged state's position)."""
        self._ended = None
        a = as_action(action)  # raises ValueError for NaN or inf
        self._ended = "stopped by an error"
        altitude = f" (altitude {r_enu[2]:.4g} m)" if status == FALSE_GROUND else ""
        raise self._divergence(PROBLEMS[status] + altitude, a, elapsed)

    def _advance(self, a: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, float, bool, float]:
        """One control step of the truth plant; NumericalError unless the result is a valid state."""
        try:
            x_new, elapsed, touched, finite, effort = self._plant.step(a, self._cur_wind, self._dt, self._nsub, obs)
        except ZeroDivisionError:
            x_new, elapsed, touched, finite, effort = self._x, 0.0, False, None, 0.0
        if finite is None:
            problem = PROBLEMS[ZERO_DIVISION]
        elif not finite:
            problem = PROBLEMS[NON_FINITE]
        elif touched and abs(x_new[2]) > TOUCHDOWN_TOLERANCE:
            problem = f"{PROBLEMS[FALSE_GROUND]} (altitude {-x_new[2]:.4g} m)"
        elif not self._inside_bounds(obs):
            problem = PROBLEMS[OUTSIDE_BOUNDS]
        else:
            return x_new, elapsed, bool(touched), effort
        raise self._divergence(problem, a, elapsed)

    def _divergence(self, problem: str, a: np.ndarray, elapsed: float) -> NumericalError:
        """The error of a step from the current state that ended in ``problem`` after ``elapsed`` [s]."""
        return NumericalError(
            f"the integration diverged: {problem} at t = {self._t + elapsed:.3f} s after action {a.tolist()} "
            f"from state {self._x.tolist()} with wind {self._cur_wind.tolist()} (ENU). The flight left the envelope "
            "the fixed-step RK4 follows (titan_env.start: airspeed * dt/substeps <= 1 m at surface density); "
            "use more integrator.substeps or a gentler wind"
        )

    # -- helpers ---------------------------------------------------------------------------------

    def _inside_bounds(self, obs: np.ndarray) -> bool:
        """Whether the observation's first 15 entries lie in the observation space (compiled, as the vector
        env checks them)."""
        return inside_bounds(obs, self._bounds)

    def _obs(self) -> np.ndarray:
        base = state_to_obs(self._x)
        if self._episode.wind_estimate_noise is not None:
            base = np.concatenate([base, self._wind_estimate()])
        obs = base.astype(np.float32)
        if self._spreads.navigation_noise:
            add_navigation_noise(obs, self._spreads, self._nav_rng)
        return self._channel(obs) if self._channel is not None else obs

    def _wind_estimate(self) -> np.ndarray:
        return self._cur_wind[:2] + self._episode.wind_estimate_noise * self._noise_rng.standard_normal(2)

    def _info(self, r_enu: np.ndarray | None = None) -> dict:
        if r_enu is None:
            r_enu = ned_to_enu(self._x[R_N])
        return {"position_enu": r_enu, "velocity_enu": ned_to_enu(self._x[V_N]), "time": self._t}

    @property
    def episode_state(self) -> EpisodeState:
        """The current episode (see :class:`EpisodeState`); RuntimeError before the first reset."""
        if self._x is None:
            raise RuntimeError("the env has no episode; call reset() first")
        return EpisodeState(
            self._episode,
            self._x.copy(),
            self._t,
            self._effort,
            self._cur_wind.copy(),
            self.true_model,
            self._wind,
            self._noise_rng,
            self._spreads.navigation_noise,
            self._plant,
            self._channel,
        )

    @property
    def state(self) -> np.ndarray:
        """The full internal state (15,) (NED/FRD layout of ``titan_physics.layout``), a copy. With a
        truth model, its navigation state without sensor errors (``titan_physics.multibody``); the
        truth's own state is ``truth_state``."""
        return self._x.copy()

    @property
    def navigation_spec(self) -> truths.NavigationSpec:
        """The navigation's design data of the current episode's truth model
        (``titan_physics.truth.NavigationSpec``: the sensors' mounting and the nominal latency), what
        a flight computer knows by design; never the episode's draw."""
        return self.truth.navigation

    @property
    def truth_state(self) -> np.ndarray:
        """The truth model's full state, a copy: (22,) multibody (``titan_physics.multibody``) or (15,)."""
        return (self._plant.x if self._plant is not None else self._x).copy()

    @property
    def wind_model(self) -> WindModel:
        """The wind model of the current episode (its hidden truth; policies must not read it)."""
        return self._wind

    @property
    def time(self) -> float:
        return self._t

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .render import TrajectoryRenderer

        if self._renderer is None:
            self._renderer = TrajectoryRenderer(self.render_mode)
        return self._renderer.draw(self._history)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
