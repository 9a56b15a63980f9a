"""The SCvx expert's settings (``ExpertSettings``) and its identification priors (``IDENTIFICATION_PRIORS``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from guidance.scvx import TRUST_REGIONS
from titan_physics.dispersions import BRAKE_COEFFICIENTS, FORCE_COEFFICIENTS, IDENTIFIABLE, MOMENT_COEFFICIENTS
from titan_physics.validation import check_range


@dataclass(frozen=True)
class IdentificationPrior:
    """The expert's prior on the multipliers it identifies (``ExpertSettings.identify``): 1-sigma
    relative spreads [-] about a prior mean of 1, per group of aerodynamic coefficients (the groups
    of ``titan_physics.dispersions``: force, moment and brake-effectiveness coefficients)."""

    force: float = 0.0
    moment: float = 0.0
    brake: float = 0.0

    def __post_init__(self) -> None:
        for name in ("force", "moment", "brake"):
            check_range(self, name, 0.0, 10.0)

    def sigma(self, coefficient: str) -> float:
        """The prior spread of one entry of ``IDENTIFIABLE``."""
        if coefficient in FORCE_COEFFICIENTS:
            return self.force
        if coefficient in MOMENT_COEFFICIENTS:
            return self.moment
        if coefficient in BRAKE_COEFFICIENTS:
            return self.brake
        raise ValueError(f"coefficient {coefficient!r} is not identified; allowed: {list(IDENTIFIABLE)}")


#: The expert's named identification priors (``ExpertSettings.identify_prior``). "titan": the
#: designer's uncertainty of the Titan aerodynamics, 10 % on the force and moment coefficients and
#: 20 % on the brake effectiveness (the same figures as the simulator's "titan" dispersions,
#: docs/model.md "Dispersions", but its own statement: widening the simulator's spreads leaves it).
#: What ``ExpertSettings.payload_attitude`` takes.
PAYLOAD_ATTITUDES = ("observer", "measured")

IDENTIFICATION_PRIORS = {
    "none": IdentificationPrior(),
    "titan": IdentificationPrior(force=0.10, moment=0.10, brake=0.20),
}


@dataclass(frozen=True)
class ExpertSettings:
    """SCvx expert settings.

    replan_interval: seconds of flight between re-plans [s]; None plans once per episode.
    final_replan_interval: the re-plan interval [s] once the plan has less than ``final_phase``
        seconds to go (late re-plans are short and cheap, and correct the last gusts).
    min_time_to_go: no re-plan when the last plan's remaining time is below this [s].
    wind_prior_std: prior standard deviation of each wind component [m/s].
    wind_walk_std: random-walk intensity of the wind state [m/s per sqrt(s)].
    measurement_std: (position [m], velocity [m/s], rates [rad/s]) noise of the observation
        (float32 rounding and the unmodelled change of the wind within a step).
    lqr: track the plan with time-varying LQR between re-plans (else feed-forward only).
    drag_margin: the planner's model has the canopy's zero-lift drag C_D0 raised by this fraction
        (energy management: the plan assumes a slightly worse glide, so that the flight keeps a
        reserve against the unknown wind, which later re-plans burn off); 0 plans on the true model.
    replan_iterations: SCvx iteration cap of a warm-started re-plan (the first plan of an episode
        gets the SCvx settings' own cap); a re-plan that has not converged by then is still flown
        when its virtual control is negligible, i.e. it is dynamically feasible.
    plan_iteration_budget: the SCvx iterations one plan call may spend over all its solves (the
        first plan with its polish, a re-plan with its out-of-reach chain; ``PlanOptions.
        iteration_budget``): it bounds a plan's time, as a flight computer's re-plan deadline
        needs. Once it is spent the planner returns the best usable plan of the solves it made.
        None: unbounded.
    replan_trust_region: the SCvx trust region of warm re-plans, "adaptive" (ratio test; default)
        or "penalized" (the SCvx settings' Table 3 variant, as the first plan uses); see
        ``ParafoilPlanner``.
    wind_replan_change: the first plan is made blind (the filter has no estimate at t = 0, so it
        assumes still air); once the filter has ``wind_replan_updates`` updates, a re-plan comes at
        once if its estimate differs from the wind the plan assumed by more than this [m/s]
        (counted as ``wind_replans``); None never, nor when ``replan_interval`` is None. In a
        steady 1.5-2 m/s wind the first scheduled re-plan (3 s) came too late: the flight had been
        carried downwind out of reach.
    wind_replan_updates: filter updates (control steps) before that check.
    identify_turn_gain: estimate online the turn-authority multiplier k on the nominal model's
        C_n,delta_a (the turn-rate gain that fielded precision-airdrop systems identify in flight):
        the wind filter's state becomes (w, k), and every plan, its LQR gains and the filter's
        own predictions use the model with C_n,delta_a x k. The expert still never reads the
        simulator's parameters; it learns k from the observed response to its own brakes.
    turn_gain_prior_std: prior standard deviation of k (prior mean 1) [-].
    turn_gain_walk_std: random-walk intensity of k [1 / sqrt(s)].
    turn_gain_replan_change: a plan is made on the new model only once k has moved by more than
        this from the k of the planner's model [-] (also the threshold of ``identify``'s multipliers).
    identify: names of model parameters (entries of ``titan_physics.dispersions.IDENTIFIABLE``: the
        aerodynamic coefficients; "all" names every one) whose multipliers on the nominal
        model the filter also estimates (an extended Kalman filter on (w, multipliers); the
        sensitivities by finite differences of the one-step flow); plans, LQR gains and the
        filter's predictions use the nominal model with the estimated multipliers. Empty: none.
        Not with ``identify_turn_gain`` (which is ``identify=("Cn_da",)`` with its own prior).
    identify_prior: the 1-sigma prior spreads of those multipliers (prior mean 1): a name in
        ``IDENTIFICATION_PRIORS``, the designer's own statement of how uncertain the model is (its
        own table, apart from the simulator's ``DISPERSION_PRESETS``; never the simulator's draw).
    innovation_gate: the filter's gate on the normalised innovation squared (chi-square with 9
        degrees of freedom when its model explains a measurement); a measurement beyond it is
        down-weighted onto the gate (its covariance inflated) instead of pulling the estimate
        away: a measurement that the filter's model cannot explain (late or biased navigation, an
        unmodelled vehicle). For a filter that identifies the model (``identify``) and so should
        explain every measurement: its values stay below about 10 on the design model, with or
        without the parametric dispersions. None: no gate (the wind-only filter plans on a model
        it knows to be approximate, and its values reach 1e5 under the dispersions while it flies
        well).
    wind_limit: the largest wind speed the filter may estimate [m/s] (Titan's near-surface winds
        are below about 2 m/s, docs/model.md "Wind"; the limit only keeps a diverging estimate
        physical).
    observation_latency: the navigation's nominal latency [s] (a design value, from the
        navigation's specification; whole control steps): the filter pairs each observation with
        the command flown when it was measured, and the plans and the tracking start from the
        observed state predicted forward over the latency with the commands flown since, as
        flight software does. 0: observations are current. None (the default): the env's
        ``navigation_spec.latency`` (``titan_physics.truth.NavigationSpec``, the nominal latency
        of its truth model's navigation, never the episode's draw; 0 for an env without one).
    payload_measurement_std: ``measurement_std`` for a navigation mounted on the payload (the env's
        ``navigation_spec.mounting == "payload"``, a two-body vehicle): the payload's swing and
        twist against the canopy, which the rigid design model does not have, enter the measured
        velocity and rates as noise of about this size. None: ``measurement_std`` whatever the
        mounting.
    payload_attitude: the attitude and body rates the expert plans and filters from with a
        payload-mounted navigation: "observer" (the default), the design model's own, propagated
        each step from the last estimate with the command flown, its position and velocity reset
        to the measurement and its heading turned towards the measured air-velocity heading by
        ``heading_gain``: the design model's attitude that explains the measured motion (the
        payload's hangs, swings and twists against the canopy, and predicted from it the design
        model cannot explain the next measurement); "measured": the navigation's (the
        payload's). A rigidly mounted navigation's attitude is always the measured one.
    heading_gain: the fraction of the heading difference between the measured air velocity and
        the observer's that each step turns the observer by, in (0, 1].
    stale_plan_limit: a plan is flown at most this long [s] past the last re-plan that should have
        replaced it; when every re-plan in that time has failed, the homing law flies (the
        documented fallback, ``fallback_law_steps``) until a cold plan succeeds, instead of
        flying a stale plan to the ground.
    """

    replan_interval: float | None = 3.0
    final_replan_interval: float = 1.0
    final_phase: float = 12.0
    min_time_to_go: float = 1.0
    wind_prior_std: float = 1.0
    wind_walk_std: float = 0.1
    measurement_std: tuple[float, float, float] = (1e-4, 1e-4, 1e-4)
    lqr: bool = True
    drag_margin: float = 0.0
    replan_iterations: int = 5
    plan_iteration_budget: int | None = None
    replan_trust_region: str = "adaptive"
    wind_replan_change: float | None = 0.15
    wind_replan_updates: int = 2
    identify_turn_gain: bool = False
    turn_gain_prior_std: float = 0.2
    turn_gain_walk_std: float = 0.002
    turn_gain_replan_change: float = 0.02
    identify: tuple[str, ...] | str = ()
    identify_prior: str = "titan"
    innovation_gate: float | None = None
    wind_limit: float = 20.0
    observation_latency: float | None = None
    payload_measurement_std: tuple[float, float, float] | None = (1e-2, 3e-2, 1e-2)
    payload_attitude: str = "observer"
    heading_gain: float = 0.5
    stale_plan_limit: float = 6.0

    def __post_init__(self) -> None:
        if self.replan_trust_region not in TRUST_REGIONS:
            raise ValueError(
                f"ExpertSettings.replan_trust_region = {self.replan_trust_region!r}; allowed: {list(TRUST_REGIONS)}"
            )
        if self.replan_interval is not None:
            check_range(self, "replan_interval", 0.05, 1e4)
        check_range(self, "min_time_to_go", 0.0, 1e4)
        check_range(self, "final_replan_interval", 0.05, 1e4)
        check_range(self, "final_phase", 0.0, 1e4)
        check_range(self, "wind_prior_std", 0.0, 100.0, lo_open=True)
        check_range(self, "wind_walk_std", 0.0, 100.0)
        check_range(self, "drag_margin", 0.0, 1.0)
        if self.wind_replan_change is not None:
            check_range(self, "wind_replan_change", 0.0, 100.0, lo_open=True)
        if not (isinstance(self.wind_replan_updates, int) and 1 <= self.wind_replan_updates <= 1000):
            raise ValueError(
                f"ExpertSettings.wind_replan_updates = {self.wind_replan_updates!r}; allowed: an int in [1, 1000]"
            )
        if not (isinstance(self.replan_iterations, int) and 1 <= self.replan_iterations <= 1000):
            raise ValueError(
                f"ExpertSettings.replan_iterations = {self.replan_iterations!r}; allowed: an int in [1, 1000]"
            )
        if self.plan_iteration_budget is not None and not (
            isinstance(self.plan_iteration_budget, int) and 1 <= self.plan_iteration_budget <= 10000
        ):
            raise ValueError(
                f"ExpertSettings.plan_iteration_budget = {self.plan_iteration_budget!r}; "
                "allowed: None or an int in [1, 10000]"
            )
        check_range(self, "turn_gain_prior_std", 0.0, 10.0, lo_open=True)
        check_range(self, "turn_gain_walk_std", 0.0, 10.0)
        check_range(self, "turn_gain_replan_change", 0.0, 10.0)
        if self.identify == "all":
            object.__setattr__(self, "identify", IDENTIFIABLE)
        object.__setattr__(
            self, "identify", (self.identify,) if isinstance(self.identify, str) else tuple(self.identify)
        )
        bad = [n for n in self.identify if n not in IDENTIFIABLE]
        if bad or len(set(self.identify)) != len(self.identify):
            raise ValueError(
                f"ExpertSettings.identify = {list(self.identify)}; allowed: distinct names of {list(IDENTIFIABLE)}"
            )
        if self.identify and self.identify_turn_gain:
            raise ValueError("ExpertSettings: identify and identify_turn_gain together; allowed: one of them")
        if self.identify_prior not in IDENTIFICATION_PRIORS:
            raise ValueError(
                f"ExpertSettings.identify_prior = {self.identify_prior!r}; "
                f"allowed: one of {list(IDENTIFICATION_PRIORS)}"
            )
        if self.identify and any(IDENTIFICATION_PRIORS[self.identify_prior].sigma(n) <= 0 for n in self.identify):
            raise ValueError(
                f"ExpertSettings.identify_prior = {self.identify_prior!r} gives a zero spread to one of "
                f"{list(self.identify)}; allowed: a prior that spreads them"
            )
        if self.innovation_gate is not None:
            check_range(self, "innovation_gate", 1.0, 1e12)
        check_range(self, "wind_limit", 0.0, 1e3, lo_open=True)
        if self.observation_latency is not None:
            check_range(self, "observation_latency", 0.0, 5.0)
        for name in ("measurement_std", "payload_measurement_std"):
            std = getattr(self, name)
            if std is None and name == "payload_measurement_std":
                continue
            if not (isinstance(std, tuple | list) and len(std) == 3 and all(_positive(v) for v in std)):
                raise ValueError(
                    f"ExpertSettings.{name} = {std!r}; allowed: three positive numbers (position, velocity, rates)"
                    + (" or None" if name == "payload_measurement_std" else "")
                )
            object.__setattr__(self, name, tuple(float(v) for v in std))
        check_range(self, "stale_plan_limit", 0.0, 1e4, lo_open=True)
        if self.payload_attitude not in PAYLOAD_ATTITUDES:
            raise ValueError(
                f"ExpertSettings.payload_attitude = {self.payload_attitude!r}; allowed: {list(PAYLOAD_ATTITUDES)}"
            )
        check_range(self, "heading_gain", 0.0, 1.0, lo_open=True)


def _positive(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
