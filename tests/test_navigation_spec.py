"""The navigation's design data (``NavigationSpec``): what each truth model declares, what the env
reports per episode, and how the expert's filter and latency compensation are set from it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
import titan_env  # noqa: F401  (registers the env)
from agents.expert import ExpertSettings
from titan_physics.truth import TRUTH_PRESETS, NavigationSpec, SensorParams, TruthModel, TruthSpreads


def test_each_truth_declares_its_navigation():
    assert TRUTH_PRESETS["rigid"].navigation == NavigationSpec("body", 0.0)
    assert TRUTH_PRESETS["multibody"].navigation == NavigationSpec("payload", 0.0)
    # the nominal latency is the centre of the drawn spread (0.1-0.3 s), never an episode's draw
    structural = TRUTH_PRESETS["structural"].navigation
    assert structural.mounting == "payload" and structural.latency == pytest.approx(0.2)
    assert TRUTH_PRESETS["structural-nav"].navigation.latency == pytest.approx(0.2)
    assert TruthModel(sensors=SensorParams(latency=0.3)).navigation == NavigationSpec("body", 0.3)
    assert TruthModel(spreads=TruthSpreads(latency=(0.0, 0.4))).navigation.latency == pytest.approx(0.2)
    with pytest.raises(ValueError, match="mounting"):
        NavigationSpec(mounting="canopy")
    with pytest.raises(ValueError, match="latency"):
        NavigationSpec(latency=-0.1)


def test_the_env_reports_the_episode_truths_navigation():
    env = gym.make("TitanParafoil-v0")
    env.reset(seed=0)
    assert env.unwrapped.navigation_spec == NavigationSpec()
    env.reset(seed=0, options={"truth": "structural"})
    assert env.unwrapped.navigation_spec == TRUTH_PRESETS["structural"].navigation
    env.reset(seed=0)  # options do not persist
    assert env.unwrapped.navigation_spec == NavigationSpec()


def test_the_expert_flies_with_the_settings_of_its_navigation():
    """Rigid navigation: the settings themselves (so the design-model world flies as before, bit for
    bit); a payload-mounted one: the payload's measurement noise and the nominal latency; an
    explicit latency or ``payload_measurement_std=None`` overrides the design data."""
    env = gym.make("TitanParafoil-v0")
    expert = agents.load_policy("expert", env)
    env.reset(seed=0)
    s = expert.flight_settings()
    assert s.observation_latency == 0.0 and s.measurement_std == ExpertSettings().measurement_std
    env.reset(seed=0, options={"truth": "structural"})
    s = expert.flight_settings()
    assert s.observation_latency == pytest.approx(0.2)
    assert s.measurement_std == ExpertSettings().payload_measurement_std
    fixed = agents.load_policy("expert", env, observation_latency=0.1, payload_measurement_std=None)
    s = fixed.flight_settings()
    assert s.observation_latency == 0.1 and s.measurement_std == ExpertSettings().measurement_std


def test_an_episodes_filter_uses_its_flight_settings():
    env = gym.make("TitanParafoil-v0", wind="titan")
    expert = agents.load_policy("expert", env, replan_interval=None)
    obs, _ = env.reset(seed=0, options={"truth": "multibody"})
    expert.reset()
    expert.predict(obs)
    ep = expert._episodes[0]
    sp, sv, sr = ExpertSettings().payload_measurement_std
    assert np.allclose(np.diag(ep.wind.R), [sp**2] * 3 + [sv**2] * 3 + [sr**2] * 3)


@pytest.mark.parametrize(
    "value", [(0.0, 1e-2, 1e-2), (1e-2, 1e-2), (1e-2, float("nan"), 1e-2), "small", (True, 1e-2, 1e-2)]
)
def test_the_payload_measurement_noise_is_checked(value):
    with pytest.raises(ValueError, match="payload_measurement_std"):
        ExpertSettings(payload_measurement_std=value)


def _mean_nis(env, payload_attitude: str, seed: int) -> tuple[float, object]:
    expert = agents.load_policy("expert", env, replan_interval=None, payload_attitude=payload_attitude)
    obs, _ = env.reset(seed=seed, options={"truth": "multibody"})
    expert.reset()
    nis = []
    for _ in range(300):
        action, _ = expert.predict(obs)
        nis.append(expert._episodes[0].wind.last_nis)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return float(np.mean(nis[10:])), expert._episodes[0]


def test_the_observer_explains_a_payload_mounted_navigation():
    """On the two-body vehicle the navigation measures the payload, which hangs about 5 deg nose-down
    from the canopy and swings and twists against it. Predicted from the measured attitude, the
    design model cannot explain the next measurement; from the observer's attitude (the design
    model's own, its velocity reset to the measurement) it can: the filter's mean normalised
    innovation squared falls by more than 10x (measured: about 0.2 against 8 on seeds 3 and 4, ad
    hoc runs of this flight; the rates' innovations are the observer's own, about 0). The
    analysis bound's preset keeps the measured attitude."""
    env = gym.make("TitanParafoil-v0", wind="titan")
    observer, ep = _mean_nis(env, "observer", seed=3)
    measured, ep_measured = _mean_nis(env, "measured", seed=3)
    assert ep.observer and ep.x_obs is not None and not ep_measured.observer
    assert observer < measured / 10.0, (observer, measured)
    bound = agents.load_policy("expert-canopy-attitude", env)
    obs, _ = env.reset(seed=3, options={"truth": "multibody"})
    bound.reset()
    bound.predict(obs)
    assert not bound._episodes[0].observer


def test_a_rigid_navigation_keeps_the_measured_attitude():
    env = gym.make("TitanParafoil-v0", wind="titan")
    expert = agents.load_policy("expert", env, replan_interval=None)
    obs, _ = env.reset(seed=0)
    expert.reset()
    for _ in range(3):
        action, _ = expert.predict(obs)
        obs, *_ = env.step(action)
    ep = expert._episodes[0]
    assert not ep.observer and ep.x_obs is None


@pytest.mark.parametrize("field, value", [("payload_attitude", "canopy"), ("heading_gain", 0.0), ("heading_gain", 1.5)])
def test_the_observer_settings_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        ExpertSettings(**{field: value})
