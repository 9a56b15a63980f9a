"""The SB3 adapter of the native vector env (agents.vec_adapter): SB3's VecEnv semantics, the same
as DummyVecEnv over single envs, and PPO training on it with VecNormalize, callbacks and evaluation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import titan_env
from agents.vec_adapter import SB3VecEnv, make_native_vec_env

ENV_ID = titan_env.ENV_ID
KW = {"r0_scale": 0.15, "max_time": 9.0}


def test_adapter_matches_dummy_vec_env_of_single_envs():
    native = make_native_vec_env(3, monitor=False, r0_scale=0.15)
    dummy = DummyVecEnv([lambda: gym.make(ENV_ID, r0_scale=0.15) for _ in range(3)])
    for venv in (native, dummy):
        venv.seed(8)
        venv.set_options([{"max_time": 9.0}, {}, {"v0_scale": 1.1}])  # per-env options
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    for k in range(240):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {k}")
        np.testing.assert_array_equal(r1, r2, err_msg=f"step {k}")
        np.testing.assert_array_equal(d1, d2, err_msg=f"step {k}")
        for e, (x, y) in enumerate(zip(i1, i2, strict=True)):
            assert set(x) == set(y), f"step {k} env {e}: {sorted(x)} != {sorted(y)}"
            for key in x:
                np.testing.assert_array_equal(x[key], y[key], err_msg=f"step {k} env {e}: {key}")
            if d1[e]:
                ends["truncated" if x["TimeLimit.truncated"] else "terminated"] += 1
    assert ends["terminated"] >= 3 and ends["truncated"] >= 1, ends
    for x, y in zip(native.reset_infos, dummy.reset_infos, strict=True):
        np.testing.assert_array_equal(x["position_enu"], y["position_enu"])


def test_adapter_refuses_next_step_autoreset():
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(gym.make_vec(ENV_ID, num_envs=2))


def test_malformed_action_batches_are_a_clear_value_error_through_the_adapter():
    """Through VecMonitor, the adapter and the feature and shaping wrappers; the batch steps on afterwards."""
    venv = make_native_vec_env(2, features=True, shaping_gamma=0.99, **KW)
    venv.seed(0)
    venv.reset()
    bad = [
        (np.array([[0.0, 0.0], [np.nan, 0.0]], dtype=np.float32), r"actions of envs \[1\] contain NaN or inf; allowed"),
        (np.full((2, 2), np.inf), r"actions of envs \[0, 1\] contain NaN or inf; allowed"),
        (np.zeros((3, 2), dtype=np.float32), r"shape \(3, 2\); allowed: \(2, 2\)"),
        (np.array([["a", "b"]] * 2), r"not an array of real numbers; allowed: \(2, 2\)"),
    ]
    for actions, match in bad:
        with pytest.raises(ValueError, match=match):
            venv.step(actions)
    obs, reward, dones, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert np.isfinite(obs).all() and np.isfinite(reward).all() and len(infos) == 2


def test_ppo_learns_on_the_native_vec_env_with_vecnormalize_callbacks_and_evaluation(tmp_path):
    options = {"decision_interval": 5, "features": True, "shaping_gamma": 0.99, "start": "random", **KW}
    venv = VecNormalize(make_native_vec_env(4, **options), gamma=0.99)
    eval_env = VecNormalize(make_native_vec_env(2, **options), training=False, norm_reward=False)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, gamma=0.99, seed=0, device="cpu")
    callback = EvalCallback(eval_env, n_eval_episodes=2, eval_freq=32, log_path=str(tmp_path), verbose=0)
    model.learn(total_timesteps=256, callback=callback)
    assert model.num_timesteps == 256
    assert (tmp_path / "evaluations.npz").exists()
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=2)
    assert np.isfinite(mean)
    assert venv.obs_rms.count > 256  # VecNormalize saw the feature observations
