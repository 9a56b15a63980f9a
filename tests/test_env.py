"""TitanParafoil-v0's contract: spaces, options, determinism, pickling, checkers, rendering."""

import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

from titan_env import ConstantWind, EnvConfig, RewardWeights, TitanParafoilEnv, scenarios


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(np.append(obs, r))
        if term or trunc:
            break
    return out, info


def test_fresh_interpreter_can_make_by_module_path():
    code = "import gymnasium as gym; e = gym.make('titan_env:TitanParafoil-v0'); print(e.reset(seed=0)[0].shape)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "(15,)" in res.stdout


def test_spaces_and_nominal_start():
    env = gym.make("TitanParafoil-v0", wind="none")
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (15,)
    np.testing.assert_allclose(obs[0:3], [9, -7, 183])
    np.testing.assert_allclose(obs[3:6], [9, 0, -8])
    # level, heading along the horizontal velocity (East): yaw = +90 deg about NED down
    np.testing.assert_allclose(obs[6:10], [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], atol=1e-7)
    np.testing.assert_array_equal(obs[10:15], 0)
    assert set(info) == {"position_enu", "velocity_enu", "time"}
    assert info["time"] == 0.0


def test_scaled_and_explicit_starts():
    env = gym.make("TitanParafoil-v0", wind="none", r0_scale=1.2, v0_scale=0.8)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[0:3], 1.2 * scenarios.NOMINAL_R0_ENU, rtol=1e-6)
    np.testing.assert_allclose(obs[3:6], 0.8 * scenarios.NOMINAL_V0_ENU, rtol=1e-6)
    obs, _ = env.reset(seed=0, options={"r0": [1.0, 2.0, 50.0], "v0": [0.0, 4.0, -3.0]})
    np.testing.assert_allclose(obs[0:6], [1, 2, 50, 0, 4, -3], rtol=1e-6)
    obs, _ = env.reset(seed=0)  # per-episode options do not persist
    np.testing.assert_allclose(obs[0:3], 1.2 * scenarios.NOMINAL_R0_ENU, rtol=1e-6)


def test_random_start_covers_the_grid():
    env = gym.make("TitanParafoil-v0", wind="none", start="random")
    alts = [env.reset(seed=s)[0][2] for s in range(200)]
    assert min(alts) < 0.8 * 183 + 5 and max(alts) > 1.2 * 183 - 5


def test_episode_to_touchdown_and_info():
    env = gym.make("TitanParafoil-v0", wind="titan")
    obs, info = env.reset(seed=1)
    total, steps = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(np.array([0.0, -0.5], np.float32))
        assert np.all(np.isfinite(obs))
        total += r
        steps += 1
        if term or trunc:
            break
    assert term and not trunc
    for key in ("miss_distance", "touchdown_speed", "control_effort", "position_enu", "velocity_enu", "time"):
        assert key in info
    assert info["position_enu"][2] == 0.0
    assert info["miss_distance"] == pytest.approx(np.hypot(*info["position_enu"][:2]))
    # a = (0, -0.5) -> delta = (0.5, 0.25): delta_s = 0.375, delta_a = -0.25
    assert info["control_effort"] == pytest.approx((0.375**2 + 0.25**2) * info["time"], rel=1e-9)
    w = RewardWeights()
    expect = (
        -w.control_effort * info["control_effort"] - info["miss_distance"] - w.touchdown_speed * info["touchdown_speed"]
    )
    assert total == pytest.approx(expect, rel=1e-9)
    assert 40 < info["time"] < 80


def test_truncation_at_time_limit():
    env = gym.make("TitanParafoil-v0", wind="none", max_time=5.0)
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, trunc, info = env.step(env.action_space.sample())
        if term or trunc:
            break
    assert trunc and not term and info["time"] == pytest.approx(5.0)


def test_actions_are_clipped_and_nan_raises():
    env = gym.make("TitanParafoil-v0", wind="none")
    env.reset(seed=0)
    a, *_ = env.step(np.array([5.0, -7.0]))
    env.reset(seed=0)
    b, *_ = env.step(np.array([1.0, -1.0]))
    np.testing.assert_array_equal(a, b)
    for bad in ([np.nan, 0.0], [0.0, np.inf]):
        with pytest.raises(ValueError, match="NaN or inf"):
            env.step(np.array(bad))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"wnd": "none"}, "unknown option"),
        ({"wind": "hurricane"}, "wind"),
        ({"r0_scale": -1.0}, "r0_scale"),
        ({"start": "anywhere"}, "start"),
        ({"r0": [0, 0, -5]}, "r0"),
        ({"v0": [1, 2]}, "v0"),
        ({"max_time": float("nan")}, "max_time"),
        ({"reward": {"mis": 1}}, r"reward: unknown field\(s\) \['mis'\]"),
        ({"reward": 3}, "reward = 3; allowed: a RewardWeights"),
        ({"aero": {"CL0": float("nan")}}, "CL0"),
    ],
)
def test_bad_options_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("TitanParafoil-v0", **kwargs)
    env = gym.make("TitanParafoil-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=kwargs)


def test_user_supplied_wind_and_noisy_estimate():
    env = gym.make("TitanParafoil-v0", wind=ConstantWind((0.5, -0.3, 0.0)), wind_estimate_noise=0.05)
    assert env.observation_space.shape == (17,)
    obs, _ = env.reset(seed=0)
    assert abs(obs[15] - 0.5) < 0.3 and abs(obs[16] + 0.3) < 0.3
    with pytest.raises(ValueError, match="wind_estimate_noise"):
        gym.make("TitanParafoil-v0").reset(options={"wind_estimate_noise": 0.1})

    class Gusty:
        def reset(self, rng):
            self.k = rng.uniform(0.1, 0.2)

        def velocity(self, t, r):
            return np.array([self.k, 0.0, 0.0])

    env = gym.make("TitanParafoil-v0", wind=Gusty())
    env.reset(seed=0)
    env.step(np.zeros(2))


def test_bit_identical_for_the_same_seed():
    env1 = gym.make("TitanParafoil-v0", wind="titan", start="random")
    env2 = gym.make("TitanParafoil-v0", wind="titan", start="random")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (300, 2))
    a, ia = rollout(env1, 42, actions)
    b, ib = rollout(env2, 42, actions)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c, _ = rollout(env1, 43, actions)
    assert not np.array_equal(a[0], c[0]) or not np.array_equal(a[-1], c[-1])


def test_pickles_mid_episode():
    env = gym.make("TitanParafoil-v0", wind="titan")
    env.reset(seed=5)
    for _ in range(20):
        env.step(np.array([0.2, -0.3]))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = env.step(np.array([0.5, -0.1]))
        b = clone.step(np.array([0.5, -0.1]))
        np.testing.assert_array_equal(a[0], b[0])


def test_gymnasium_and_sb3_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("TitanParafoil-v0").unwrapped, skip_render_check=False)
        sb3_check_env(TitanParafoilEnv(), warn=True)
    messages = [str(w.message) for w in caught]
    # Left on purpose (docs/model.md): none.
    assert not [m for m in messages if "human" not in m], messages


def test_make_vec():
    envs = gym.make_vec("TitanParafoil-v0", num_envs=2, vectorization_mode="sync", wind="none")
    obs, info = envs.reset(seed=[0, 1])
    assert obs.shape == (2, 15)
    obs, r, term, trunc, info = envs.step(np.zeros((2, 2), np.float32))
    assert r.shape == (2,)
    envs.close()


def test_render_rgb_array():
    env = gym.make("TitanParafoil-v0", render_mode="rgb_array", wind="none")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([0.0, 1.0]))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0
    env.close()


def test_scenarios():
    assert len(scenarios.paper_cells()) == 13 and len(set(scenarios.paper_cells())) == 13
    assert len(scenarios.full_grid()) == 49
    assert set(scenarios.paper_cells()) <= set(scenarios.full_grid())
    assert scenarios.paper_cells()[0] == (1.0, 1.0)
    with pytest.raises(ValueError, match="grid"):
        scenarios.grid("huge")


def test_env_config_is_a_value():
    cfg = EnvConfig.from_kwargs(None, wind="none")
    assert EnvConfig.from_kwargs(cfg, r0_scale=1.1).r0_scale == 1.1 and cfg.r0_scale == 1.0
