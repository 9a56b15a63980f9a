"""Truth models: what the simulator flies, kept apart from the design model the guidance plans on.

A :class:`TruthModel` names the body model (``"rigid"``: the design model's 6DoF rigid body;
``"multibody"``: the canopy-payload model of ``titan_physics.multibody``), the actuator
imperfections (``titan_physics.actuators``), the sensor imperfections (:class:`SensorParams`:
latency, white noise and slow bias of the navigation solution) and the per-episode spreads of the
structural parameters (:class:`TruthSpreads`). ``TRUTH_PRESETS`` names the documented sets:

* ``"rigid"``: the design model itself (the default; the simulator is exactly the 6DoF);
* ``"multibody"``: the canopy-payload model alone, ideal actuators and sensors;
* ``"structural"``: the multibody model with brake rate limits, dead band, rigging asymmetry,
  a brake time constant and the twist stiffness of their own, and observation latency, drawn per
  episode;
* ``"structural-nav"``: ``"structural"`` with the navigation noise of a Titan navigation stack
  (``SensorParams.titan_navigation``).

docs/model.md, "Truth models", gives each value's source or reasoning. :func:`episode` draws one
episode's structural parameters and builds the :class:`TruthPlant` that integrates them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .actuators import ActuatorParams
from .model import P_TAU, Model
from .multibody import MultibodyModel, MultibodyParams, truth_control_step
from .validation import check_range

BODIES = ("rigid", "multibody")
MOUNTINGS = ("body", "payload")


@dataclass(frozen=True)
class NavigationSpec:
    """What a vehicle's flight software knows of its navigation by design (its datasheet), never
    an episode's draw: ``mounting``, the body the navigation's sensors are mounted on ("body": the
    vehicle is one rigid body, as the design model is; "payload": the payload hanging from the canopy
    on its rigging, which swings and twists against it), and ``latency``, the nominal age of an
    observation [s] (the centre of the truth's latency spread, or its fixed latency)."""

    mounting: str = "body"
    latency: float = 0.0

    def __post_init__(self) -> None:
        if self.mounting not in MOUNTINGS:
            raise ValueError(f"NavigationSpec.mounting = {self.mounting!r}; allowed: {MOUNTINGS}")
        check_range(self, "latency", 0.0, 5.0)


@dataclass(frozen=True)
class SensorParams:
    """Imperfections of the navigation solution the observation reports (all off by default).

    latency: age of the observation [s] (quantised to whole control steps by the environment).
    position_noise, altitude_noise: 1-sigma white noise of the horizontal position and of the
      altitude [m], per axis and step.
    velocity_noise: 1-sigma white noise of each velocity component [m/s].
    attitude_noise: 1-sigma white noise of the attitude [rad] (a random rotation about each body axis).
    rate_noise: 1-sigma white noise of each body rate [rad/s].
    position_bias, altitude_bias, velocity_bias, attitude_bias: 1-sigma of a slow bias (a first-order
      Gauss-Markov process of correlation time ``bias_time`` [s], stationary from the start) on the
      same quantities.
    """

    latency: float = 0.0
    position_noise: float = 0.0
    altitude_noise: float = 0.0
    velocity_noise: float = 0.0
    attitude_noise: float = 0.0
    rate_noise: float = 0.0
    position_bias: float = 0.0
    altitude_bias: float = 0.0
    velocity_bias: float = 0.0
    attitude_bias: float = 0.0
    bias_time: float = 60.0

    def __post_init__(self) -> None:
        check_range(self, "latency", 0.0, 5.0)
        for name in ("position_noise", "altitude_noise", "position_bias", "altitude_bias"):
            check_range(self, name, 0.0, 1e3)
        for name in ("velocity_noise", "velocity_bias", "rate_noise"):
            check_range(self, name, 0.0, 10.0)
        for name in ("attitude_noise", "attitude_bias"):
            check_range(self, name, 0.0, 0.5)
        check_range(self, "bias_time", 0.1, 1e5)

    @property
    def noisy(self) -> bool:
        """Whether any white noise or bias is on."""
        return any(
            getattr(self, f.name) != 0.0 for f in dataclasses.fields(self) if f.name not in ("latency", "bias_time")
        )

    @classmethod
    def titan_navigation(cls, latency: float = 0.0) -> SensorParams:
        """What an IMU + radar altimeter + descent-camera navigation stack would report in the last
        200 m over Titan (docs/model.md, "Truth models", gives the sources and reasoning)."""
        return cls(
            latency=latency,
            position_noise=0.5,
            altitude_noise=0.2,
            velocity_noise=0.05,
            attitude_noise=math.radians(0.1),
            rate_noise=math.radians(0.05),
            position_bias=2.0,
            altitude_bias=0.3,
            velocity_bias=0.03,
            attitude_bias=math.radians(0.2),
            bias_time=60.0,
        )


def _range(obj, name: str, lo: float, hi: float) -> None:
    value = getattr(obj, name)
    if value is None:
        return
    ok = isinstance(value, tuple) and len(value) == 2
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or not lo <= value[0] <= value[1] <= hi:
        raise ValueError(
            f"{type(obj).__name__}.{name} = {value!r}; allowed: None or a (low, high) tuple with "
            f"{lo:g} <= low <= high <= {hi:g}"
        )


@dataclass(frozen=True)
class TruthSpreads:
    """Per-episode draws of the structural parameters (None or a factor of 1: not drawn).

    twist_stiffness: (low, high) of a log-uniform factor on ``MultibodyParams.twist_stiffness``;
    brake_time_constant: (low, high) of a uniform factor on ``TruthModel.brake_lag_factor``;
    rate_limit: (low, high) [1/s], uniform, replaces ``ActuatorParams.rate_limit``;
    dead_band: (low, high) [-], uniform, replaces ``ActuatorParams.dead_band``;
    asymmetry: 1-sigma [-] of a normal rigging asymmetry added to ``ActuatorParams.asymmetry``,
      clipped to +-3 sigma;
    latency: (low, high) [s], uniform, replaces ``SensorParams.latency``.
    Every episode draws the same six numbers in this order, whichever spreads are on, so each
    parameter's draw does not depend on the others.
    """

    twist_stiffness: tuple | None = None
    brake_time_constant: tuple | None = None
    rate_limit: tuple | None = None
    dead_band: tuple | None = None
    asymmetry: float = 0.0
    latency: tuple | None = None

    def __post_init__(self) -> None:
        _range(self, "twist_stiffness", 0.01, 100.0)
        _range(self, "brake_time_constant", 0.01, 100.0)
        _range(self, "rate_limit", 0.05, 1e3)
        _range(self, "dead_band", 0.0, 0.2)
        check_range(self, "asymmetry", 0.0, 0.1)
        _range(self, "latency", 0.0, 5.0)

    @property
    def active(self) -> bool:
        return any(getattr(self, f.name) not in (None, 0.0) for f in dataclasses.fields(self))


@dataclass(frozen=True)
class TruthModel:
    """What the simulator flies. ``body``: "rigid" | "multibody"; ``joint``: the multibody joint;
    ``actuators``, ``sensors``: fixed imperfections; ``brake_lag_factor``: the truth's brake time
    constant over the vehicle's (the design model's) [-]; ``spreads``: per-episode draws on top."""

    body: str = "rigid"
    joint: MultibodyParams = field(default_factory=MultibodyParams)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    brake_lag_factor: float = 1.0
    spreads: TruthSpreads = field(default_factory=TruthSpreads)

    def __post_init__(self) -> None:
        check_range(self, "brake_lag_factor", 0.1, 10.0)
        if self.body not in BODIES:
            raise ValueError(f"TruthModel.body = {self.body!r}; allowed: {BODIES}")
        for name, cls in (
            ("joint", MultibodyParams),
            ("actuators", ActuatorParams),
            ("sensors", SensorParams),
            ("spreads", TruthSpreads),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"TruthModel.{name} = {getattr(self, name)!r}; allowed: a {cls.__name__}")
        if self.body == "rigid" and self.spreads.twist_stiffness is not None:
            raise ValueError("TruthModel.spreads.twist_stiffness needs body='multibody' (the rigid body has no joint)")

    @property
    def navigation(self) -> NavigationSpec:
        """The navigation's design data (:class:`NavigationSpec`): the payload's mounting for a
        multibody body, and the nominal latency (the centre of ``spreads.latency`` when drawn)."""
        lat = self.spreads.latency
        latency = self.sensors.latency if lat is None else 0.5 * (lat[0] + lat[1])
        return NavigationSpec(mounting="payload" if self.body == "multibody" else "body", latency=latency)

    @property
    def is_design(self) -> bool:
        """Whether this is the design model exactly (the environment then takes its 6DoF path)."""
        return (
            self.body == "rigid"
            and self.actuators.ideal
            and self.sensors == SensorParams()
            and self.brake_lag_factor == 1.0
            and not self.spreads.active
        )


#: The documented truth models (docs/model.md, "Truth models", gives each value's reasoning).
STRUCTURAL_SPREADS = TruthSpreads(
    twist_stiffness=(1.0 / 3.0, 3.0),
    brake_time_constant=(2.0 / 3.0, 2.0),
    rate_limit=(0.5, 1.0),
    dead_band=(0.0, 0.02),
    asymmetry=0.05,
    latency=(0.1, 0.3),
)
TRUTH_PRESETS = {
    "rigid": TruthModel(),
    "multibody": TruthModel(body="multibody"),
    "structural": TruthModel(body="multibody", spreads=STRUCTURAL_SPREADS),
    "structural-nav": TruthModel(body="multibody", sensors=SensorParams.titan_navigation(), spreads=STRUCTURAL_SPREADS),
}


def resolve(spec) -> TruthModel:
    """A preset name or a ``TruthModel`` as a ``TruthModel``; ValueError otherwise."""
    if isinstance(spec, TruthModel):
        return spec
    if isinstance(spec, str) and spec in TRUTH_PRESETS:
        return TRUTH_PRESETS[spec]
    raise ValueError(f"truth = {spec!r}; allowed: one of {list(TRUTH_PRESETS)} or a TruthModel")


def draw(truth: TruthModel, rng: np.random.Generator) -> TruthModel:
    """One episode's truth: ``truth`` with its spreads drawn from ``rng`` (six numbers, always) and
    the spreads cleared."""
    s = truth.spreads
    u = rng.random(5)
    z = float(np.clip(rng.standard_normal(), -3.0, 3.0))

    def uniform(rng_pair, k):
        return rng_pair[0] + (rng_pair[1] - rng_pair[0]) * float(u[k])

    joint, act, sens = truth.joint, truth.actuators, truth.sensors
    if s.twist_stiffness is not None:
        lo, hi = math.log(s.twist_stiffness[0]), math.log(s.twist_stiffness[1])
        joint = dataclasses.replace(joint, twist_stiffness=joint.twist_stiffness * math.exp(lo + (hi - lo) * u[0]))
    lag = truth.brake_lag_factor * (uniform(s.brake_time_constant, 1) if s.brake_time_constant is not None else 1.0)
    rate = uniform(s.rate_limit, 2) if s.rate_limit is not None else act.rate_limit
    band = uniform(s.dead_band, 3) if s.dead_band is not None else act.dead_band
    asym = float(np.clip(act.asymmetry + s.asymmetry * z, -0.3, 0.3))
    act = ActuatorParams(rate_limit=rate, dead_band=band, asymmetry=asym)
    if s.latency is not None:
        sens = dataclasses.replace(sens, latency=uniform(s.latency, 4))
    return TruthModel(body=truth.body, joint=joint, actuators=act, sensors=sens, brake_lag_factor=lag)


class TruthPlant:
    """One episode's truth model bound to a (possibly dispersed) design ``Model``: its packed
    vector, its actuator vector and its state.

    ``x``: the truth state ((22,) multibody or (15,) rigid); ``navigation_state``: the design
    model's (15,) layout of what the payload's navigation would see without errors.
    """

    def __init__(self, truth: TruthModel, model: Model) -> None:
        self.truth = truth
        if truth.body == "multibody":
            self.multibody = MultibodyModel.build(model, truth.joint)
            p = self.multibody.p.copy()
        else:
            self.multibody = None
            p = model.p.copy()
        p[P_TAU] = model.vehicle.brake_time_constant * truth.brake_lag_factor
        p.setflags(write=False)
        self.p = p
        self.act = truth.actuators.packed()
        self.x = None

    def start(self, x_design: np.ndarray) -> np.ndarray:
        """Start from a design-model state (15,); returns the navigation state (15,)."""
        self.x = self.multibody.state_from_rigid(x_design) if self.multibody is not None else np.array(x_design)
        return np.array(x_design, dtype=np.float64)

    def step(self, a, w_enu, dt: float, substeps: int, obs: np.ndarray):
        """One control step (``multibody.truth_control_step``). Returns (navigation state (15,),
        elapsed [s], touched_down, finite, effort), the design path's (x_new, ...) shape."""
        xn, s, elapsed, touched, finite, effort = truth_control_step(
            self.x, a, w_enu, self.p, self.act, dt, substeps, obs
        )
        self.x = xn
        return s, elapsed, touched, finite, effort

    def info(self) -> dict:
        """The drawn structural parameters, for ``info["truth"]`` at reset."""
        t = self.truth
        return {
            "body": t.body,
            "twist_stiffness": t.joint.twist_stiffness if t.body == "multibody" else None,
            "brake_time_constant": float(self.p[P_TAU]),
            "rate_limit": t.actuators.rate_limit,
            "dead_band": t.actuators.dead_band,
            "asymmetry": t.actuators.asymmetry,
            "latency": t.sensors.latency,
        }
