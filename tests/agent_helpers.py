"""Shared helpers of the learned-agent tests: short episodes, tiny rollouts, a test prior."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

import titan_env
from agents import register_policy
from agents.learned import save_agent
from agents.residual import ResidualWrapper
from agents.training import TrainConfig

SHORT = {"max_time": 10.0}
TINY = {"n_steps": 64, "batch_size": 32, "n_epochs": 2}


class HeadingPrior:
    """Test prior: turns the ground track toward the target with a proportional heading law, and
    records how it was called."""

    def __init__(self, env=None, gain: float = 1.0) -> None:
        self.gain = gain
        self.resets = 0
        self.starts: list[bool] = []

    def reset(self) -> None:
        self.resets += 1

    def _one(self, obs):
        x, y, vx, vy = obs[0], obs[1], obs[3], obs[4]
        err = math.atan2(-y, -x) - math.atan2(vy, vx)
        err = (err + math.pi) % (2 * math.pi) - math.pi  # > 0: target to the left (ENU, counter-clockwise)
        pull = min(abs(self.gain * err), 1.0)
        return [-1.0 + 2 * pull, -1.0] if err > 0 else [-1.0, -1.0 + 2 * pull]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        if episode_start is not None:
            self.starts.append(bool(np.any(episode_start)))
        if obs.ndim == 1:
            return np.asarray(self._one(obs), np.float32), state
        return np.asarray([self._one(o) for o in obs], np.float32), state


register_policy("test-heading", lambda env, **kw: HeadingPrior(env, **kw))


def _vec_residual(prior, n_envs=1, **env_kwargs):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    kw = dict(SHORT, start="random", **env_kwargs)
    venv = DummyVecEnv([lambda: ResidualWrapper(gym.make(titan_env.ENV_ID, **kw), prior) for _ in range(n_envs)])
    venv.seed(3)
    return VecNormalize(venv, gamma=0.999)


def _config(tmp_path, agent, **kw):
    base = dict(
        agent=agent,
        timesteps=128,
        n_envs=1,
        out=str(tmp_path / "runs"),
        prior="test-heading",
        hyperparams=dict(TINY),
        env_kwargs=dict(SHORT),
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
        tensorboard=False,
    )
    if agent == "ppo":
        base.pop("prior")
    base.update(kw)
    return TrainConfig(**base)


def _saved_ppo(directory, normalize: bool = True):
    """A fresh (untrained) PPO saved as an agent directory: model.zip, agent.json and, when
    ``normalize``, vecnormalize.pkl."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([lambda: gym.make(titan_env.ENV_ID, **SHORT)])
    vn = VecNormalize(venv) if normalize else None
    model = PPO("MlpPolicy", vn or venv, seed=0, **TINY)
    save_agent(directory, model, vn, {"agent": "ppo", "obs_dim": 15, "normalize": normalize})
    return model
