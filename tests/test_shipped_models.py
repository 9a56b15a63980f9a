"""The shipped models load through load_policy and act; the training-curve plot is remade from logs."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

import titan_env  # noqa: F401
from agents import load_policy
from agents.training.plots import plot_training


@pytest.mark.parametrize("name", ["ppo", "residual"])
def test_shipped_model_loads_and_acts(name):
    env = gym.make("TitanParafoil-v0", wind="none")
    policy = load_policy(name, env)
    obs, _ = env.reset(seed=0)
    policy.reset()
    for _ in range(3):
        action, _ = policy.predict(obs, deterministic=True)
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        obs, *_ = env.step(action)


@pytest.mark.parametrize("name", ["residual_replanning", "residual_replanning_std2"])
def test_candidate_residual_loads_from_its_folder(name):
    """models/candidates/<name> (not shipped, docs/agents.md) loads by path and acts."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "models" / "candidates" / name
    env = gym.make("TitanParafoil-v0", wind="none")
    policy = load_policy("residual", env, path=str(path))
    obs, _ = env.reset(seed=0)
    policy.reset()
    action, _ = policy.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)


def test_training_curve_from_saved_logs(tmp_path):
    (tmp_path / "logs").mkdir()
    (tmp_path / "eval").mkdir()
    pd.DataFrame(
        {
            "time/total_timesteps": [2048, 4096],
            "rollout/miss_distance": [10.0, 8.0],
            "rollout/ep_rew_mean": [-12.0, -10.0],
        }
    ).to_csv(tmp_path / "logs" / "progress.csv", index=False)
    np.savez(tmp_path / "eval" / "evaluations.npz", timesteps=np.array([4096]), results=np.array([[-9.0, -8.0]]))
    out = plot_training(tmp_path)
    assert out.exists() and out.stat().st_size > 1000
    with pytest.raises(ValueError, match="progress.csv"):
        plot_training(tmp_path / "nothing")
