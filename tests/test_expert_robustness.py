"""The expert in worlds its design model does not describe: the filter's gate and guards, observation
latency compensated by prediction, and the fallback from a stale plan."""

from __future__ import annotations

import collections

import gymnasium as gym
import numpy as np
import pytest

import agents
import titan_env  # noqa: F401  (registers the env)
from agents.expert import ExpertSettings, WindEstimator
from titan_physics.dynamics import Model, integrate
from titan_physics.layout import obs_to_state


class LateObservations(gym.Wrapper):
    """Every observation k control steps old; the first repeated until k exist (the navigation
    knows the release state): the latency of ``titan_env.sensors.ObservationChannel``."""

    def __init__(self, env, k: int) -> None:
        super().__init__(env)
        self.k = k

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._buffer = collections.deque([obs] * (self.k + 1), maxlen=self.k + 1)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._buffer.append(obs)
        return self._buffer[0], reward, terminated, truncated, info


def _fly(env, policy, seed: int = 0):
    obs, info = env.reset(seed=seed)
    policy.reset()
    estimates = []
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        estimates.append(np.array(policy._episodes[0].wind.w))
        if terminated or truncated:
            return info, np.array(estimates)


def test_the_robustness_settings_are_checked():
    with pytest.raises(ValueError, match="innovation_gate"):
        ExpertSettings(innovation_gate=0.5)
    with pytest.raises(ValueError, match="wind_limit"):
        ExpertSettings(wind_limit=0.0)
    with pytest.raises(ValueError, match="observation_latency"):
        ExpertSettings(observation_latency=-0.1)
    with pytest.raises(ValueError, match="stale_plan_limit"):
        ExpertSettings(stale_plan_limit=float("nan"))


def _step(model, x, u, w_N, dt=0.1, substeps=10):
    return integrate(x, u, w_N, model.p, dt, substeps)[0]


def test_the_filter_never_yields_a_non_finite_estimate():
    """A non-finite measurement is dropped and a wild one is bounded: the estimate stays finite and
    within the wind limit, and the filter keeps learning from the good measurements after."""
    model = Model.build()
    env = gym.make("TitanParafoil-v0")
    x = obs_to_state(env.reset(seed=0)[0])
    u = np.array([0.2, 0.1])
    f = WindEstimator(ExpertSettings())
    w_true = np.array([1.0, -0.5, 0.0])
    bad = x.copy()
    bad[0] = np.nan
    x1 = _step(model, x, u, w_true)
    f.update(x, u, bad, model.p, 0.1, 10)
    assert f.rejected == 1 and np.all(np.isfinite(f.w)) and np.all(np.isfinite(f.P))
    wild = x1.copy()
    wild[3:6] += 1e4  # 10 km/s of velocity in one step
    f.update(x, u, wild, model.p, 0.1, 10)
    assert np.all(np.isfinite(f.w)) and np.linalg.norm(f.w) <= ExpertSettings().wind_limit + 1e-12
    g = WindEstimator(ExpertSettings())
    for _ in range(20):
        x1 = _step(model, x, u, w_true)
        f.update(x, u, x1, model.p, 0.1, 10)
        g.update(x, u, x1, model.p, 0.1, 10)
        x = x1
    assert np.allclose(g.w[:2], w_true[:2], atol=0.05)  # the clean filter finds the wind
    assert np.allclose(f.w[:2], w_true[:2], atol=0.05)  # and so does the one that saw garbage


def test_the_gate_down_weights_what_the_model_cannot_explain():
    """An innovation far beyond the gate moves the estimate less than the ungated filter does, by
    the ratio of the gate to the normalised innovation squared; below the gate the two agree."""
    model = Model.build()
    env = gym.make("TitanParafoil-v0")
    x = obs_to_state(env.reset(seed=0)[0])
    u = np.array([0.2, 0.1])
    x1 = _step(model, x, u, np.zeros(3))
    jump = x1.copy()
    jump[3] += 0.5  # half a metre per second of unexplained velocity
    free = WindEstimator(ExpertSettings(measurement_std=(1e-3, 1e-2, 1e-3)))
    gated = WindEstimator(ExpertSettings(measurement_std=(1e-3, 1e-2, 1e-3), innovation_gate=100.0))
    free.update(x, u, jump, model.p, 0.1, 10)
    gated.update(x, u, jump, model.p, 0.1, 10)
    assert free.last_nis > 100.0 and gated.gated == 1
    assert 0 < np.linalg.norm(gated.w) < np.linalg.norm(free.w)
    calm_free = WindEstimator(ExpertSettings(measurement_std=(1e-3, 1e-2, 1e-3)))
    calm_gated = WindEstimator(ExpertSettings(measurement_std=(1e-3, 1e-2, 1e-3), innovation_gate=100.0))
    calm_free.update(x, u, x1, model.p, 0.1, 10)
    calm_gated.update(x, u, x1, model.p, 0.1, 10)
    assert calm_gated.gated == 0 and np.array_equal(calm_free.w, calm_gated.w)


@pytest.mark.parametrize("latency", [0.0, 0.2], ids=["gated", "gated and predicted forward"])
def test_the_identifying_expert_survives_late_observations(latency):
    """Observations 0.2 s late, which the design model does not know of: the identifying expert's
    gate keeps its estimate finite and physical and it lands within 2 m here (seed 1 of the random
    starts: 0.06 m gated, 0.66 m gated and predicted forward over a known 0.2 s; ungated, its
    estimate is pulled away by the mis-paired measurements and it misses by 11.8 m, flying the
    homing law for 61 s after its re-plans failed; ad hoc runs of this test's flight)."""
    env = LateObservations(gym.make("TitanParafoil-v0", wind="titan", start="random"), 2)
    expert = agents.load_policy("expert-identify", env, observation_latency=latency)
    info, w = _fly(env, expert, seed=1)
    assert np.all(np.isfinite(w)) and np.abs(w).max() < 5.0
    assert info["miss_distance"] < 2.0, info["miss_distance"]


def test_a_stale_plan_is_not_flown_to_the_ground(monkeypatch):
    """When every re-plan fails, the plan is flown at most ``stale_plan_limit`` past its re-plan
    time; then the homing law flies (counted), and the flight still lands."""
    env = gym.make("TitanParafoil-v0", wind="titan")
    expert = agents.load_policy("expert", env)
    obs, _ = env.reset(seed=0)
    expert.reset()
    action, _ = expert.predict(obs, deterministic=True)  # the first plan succeeds
    obs, *_ = env.step(action)
    planner = expert._get_planner()

    def fail(*args, **kwargs):
        raise RuntimeError("planner unavailable")

    monkeypatch.setattr(planner, "plan", fail)
    while True:
        action, _ = expert.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    stats = expert.last_episode_stats
    assert stats["stale_plans_dropped"] == 1
    assert stats["fallback_law_used"] and stats["fallback_law_steps"] > 100
    assert terminated and not truncated and np.isfinite(info["miss_distance"])


def test_the_canopy_attitude_bound_reads_the_canopy_in_a_multibody_world_only():
    """``expert-canopy-attitude`` measures the canopy's quaternion and rates where the truth has a
    canopy (its other entries are the observation's), and the observation itself on the design model."""
    from titan_physics.multibody import MB_Q1, MB_W1

    env = gym.make("TitanParafoil-v0", wind="titan", truth="multibody")
    bound = agents.load_policy("expert-canopy-attitude", env)
    obs, _ = env.reset(seed=4)
    for _ in range(15):  # the payload swings away from the canopy within the first second
        obs, *_ = env.step(np.zeros(2, np.float32))
    x, truth, nav = bound._measured_state(0, obs), env.unwrapped.truth_state, obs_to_state(obs)
    np.testing.assert_array_equal(x[6:10], truth[MB_Q1])
    np.testing.assert_array_equal(x[10:13], truth[MB_W1])
    np.testing.assert_array_equal(x[np.r_[0:6, 13:15]], nav[np.r_[0:6, 13:15]])
    assert not np.allclose(nav[6:10], truth[MB_Q1], atol=1e-3)  # the payload's attitude is not the canopy's
    rigid = gym.make("TitanParafoil-v0", wind="titan")
    obs, _ = rigid.reset(seed=4)
    np.testing.assert_array_equal(
        agents.load_policy("expert-canopy-attitude", rigid)._measured_state(0, obs), obs_to_state(obs)
    )
    with pytest.raises(ValueError, match="TitanParafoil env"):
        agents.load_policy("expert-canopy-attitude", object())


@pytest.mark.parametrize(
    "truth, dispersions",
    [("rigid", "none"), ("rigid", "titan"), ("structural", "none"), ("structural-nav", "titan")],
    ids=["exact", "parametric", "structural", "both, noisy navigation"],
)
@pytest.mark.parametrize("name", ["expert", "expert-identify"])
def test_the_experts_estimates_stay_finite_in_every_world(name, truth, dispersions):
    """Each world of the mismatch study (the two-body vehicle with late observations; the last with
    the dispersions and a noisy, biased navigation as well), an off-nominal start in titan wind:
    every step's wind estimate and identified multipliers are finite and physical, no plan is flown
    stale, and the expert lands (the miss itself is the study's, docs/results/mismatch_full_grid)."""
    env = gym.make("TitanParafoil-v0", wind="titan", truth=truth, dispersions=dispersions)
    expert = agents.load_policy(name, env)
    obs, _ = env.reset(seed=11, options={"r0_scale": 1.1, "v0_scale": 0.9})
    expert.reset()
    while True:
        action, _ = expert.predict(obs, deterministic=True)
        assert np.all(np.isfinite(action))
        f = expert._episodes[0].wind
        assert np.all(np.isfinite(f.w)) and np.linalg.norm(f.w) <= f.s.wind_limit + 1e-9
        assert np.all(np.isfinite(f.m)) and np.all(np.isfinite(f.P))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert terminated and np.isfinite(info["miss_distance"])
    assert expert.last_episode_stats["stale_plans_dropped"] == 0
