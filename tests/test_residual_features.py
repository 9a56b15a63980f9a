"""The residual that observes its prior's guidance state (``prior_features``): the expert's features,
the wrapper's observation, the saved agent composed with a fresh expert, and the errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from agent_helpers import SHORT, HeadingPrior, _config

import titan_env
from agents import load_policy
from agents.expert.policy import GUIDANCE_FEATURES
from agents.learned import save_agent
from agents.residual import PRIOR_FEATURE_DIM, ResidualWrapper
from agents.training import TrainConfig, train
from agents.training.residual_ppo import make_residual_ppo

torch.set_num_threads(1)


def _expert_env(**kw):
    return gym.make(titan_env.ENV_ID, **SHORT, wind="constant", **kw)


def test_expert_guidance_features_follow_its_plan():
    assert len(GUIDANCE_FEATURES) == PRIOR_FEATURE_DIM
    env = _expert_env()
    expert = load_policy("expert", env)
    obs, _ = env.reset(seed=0)
    expert.reset()
    rows = []
    for t in range(30):
        a, _ = expert.predict(obs, episode_start=np.array([t == 0]))
        f = expert.guidance_features()
        assert f.shape == (1, PRIOR_FEATURE_DIM) and f.dtype == np.float32 and np.all(np.isfinite(f))
        rows.append(f[0])
        obs, *_ = env.step(a)
    rows = np.array(rows)
    # the first step flies from the state the plan starts at: no tracking error
    np.testing.assert_allclose(rows[0, 0:6], 0.0, atol=1e-9)
    # the plan's time to go falls by the control step (dt = 0.1 s) except where a re-plan came
    # (the first wind estimate's, then every 3 s)
    d = np.diff(rows[:, 6])
    assert np.sum(np.abs(d + 0.1) < 1e-4) >= 25
    assert rows[0, 6] > 30.0  # a plan to touchdown from ~180 m
    # the nominal start reaches the target: the plan aims at it, no fallback
    np.testing.assert_allclose(rows[:, 7:9], 0.0, atol=2.0)
    assert np.all(rows[:, 9] == 0.0)
    # the constant wind (East 0.5 m/s, i.e. NED (0, 0.5)) shows up in the filter's estimate
    assert abs(rows[-1, 11] - 0.5) < 0.05 and abs(rows[-1, 10]) < 0.05
    # a tracking error appears once the flight leaves its first plan's blind (still-air) start
    assert np.abs(rows[5:, 0:3]).max() > 1e-3
    with pytest.raises(RuntimeError, match="before the first predict"):
        load_policy("expert", env).guidance_features()


def test_wrapper_with_prior_features_observes_the_experts_guidance_state():
    env = _expert_env()
    expert = load_policy("expert", env)
    wrapped = ResidualWrapper(env, expert, prior_features=True)
    assert wrapped.observation_space.shape == (15 + 2 + PRIOR_FEATURE_DIM,)
    obs, _ = wrapped.reset(seed=1)
    np.testing.assert_array_equal(obs[17:], expert.guidance_features()[0])
    for _ in range(5):
        obs, *_ = wrapped.step(np.zeros(2))
        np.testing.assert_array_equal(obs[17:], expert.guidance_features()[0])
    with pytest.raises(ValueError, match="HeadingPrior, which has no guidance_features"):
        ResidualWrapper(_expert_env(), HeadingPrior(), prior_features=True)
    with pytest.raises(ValueError, match="prior_features = 1; allowed: true or false"):
        ResidualWrapper(_expert_env(), expert, prior_features=1)
    with pytest.raises(ValueError, match="prior_features with agent = 'ppo'"):
        TrainConfig(agent="ppo", prior_features=True)


def test_saved_feature_residual_flies_its_prior_exactly_when_fresh(tmp_path):
    """A fresh residual (zero correction) saved with prior_features loads with a fresh expert and
    flies exactly the expert: the saved agent rebuilds the observation it was trained on."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(
        DummyVecEnv([lambda: ResidualWrapper(_expert_env(), load_policy("expert", _expert_env()), 0.5, True)])
    )
    model = make_residual_ppo(venv, n_steps=64, batch_size=32, seed=0)
    meta = {"agent": "residual", "obs_dim": 29, "normalize": True, "residual_scale": 0.5, "prior": "expert"}
    save_agent(tmp_path / "plain_meta", model, venv, meta)
    save_agent(tmp_path / "features", model, venv, dict(meta, prior_features=True))
    env = _expert_env()
    with pytest.raises(ValueError, match="expects env observations of size 27"):
        load_policy("residual", env, path=tmp_path / "plain_meta")
    policy = load_policy("residual", env, path=tmp_path / "features")
    ref_env, ref = _expert_env(), load_policy("expert", _expert_env())
    o, _ = env.reset(seed=2)
    r, _ = ref_env.reset(seed=2)
    policy.reset()
    ref.reset()
    for t in range(20):
        a, _ = policy.predict(o, episode_start=np.array([t == 0]))
        b, _ = ref.predict(r, episode_start=np.array([t == 0]))
        np.testing.assert_array_equal(a, b)
        o, *_ = env.step(a)
        r, *_ = ref_env.step(b)
    with pytest.raises(ValueError, match="prior HeadingPrior has no guidance_features"):
        load_policy("residual", env, path=tmp_path / "features", prior=HeadingPrior())


def test_training_records_prior_features_and_a_resume_keeps_them(tmp_path):
    cfg = _config(tmp_path, "residual", prior="expert", prior_features=True, timesteps=64, n_envs=1)
    cfg = TrainConfig(**{**cfg.__dict__, "hyperparams": {"n_steps": 32, "batch_size": 32, "n_epochs": 1}})
    run = train(cfg)
    import json

    meta = json.loads((run / "agent.json").read_text())
    assert meta["prior_features"] is True and meta["obs_dim"] == 29
    with pytest.raises(ValueError, match="prior_features"):
        train(TrainConfig(**{**cfg.__dict__, "prior_features": False, "resume": str(run), "timesteps": 128}))


def test_design_envs_fly_the_design_model_beside_the_truth_model(tmp_path):
    from agents.training import make_train_env, resolve_hyperparams
    from agents.training.envs import resolve_vec_env

    cfg = _config(tmp_path, "residual", truth="structural", design_envs=1, n_envs=3, vec_env="dummy")
    hp = resolve_hyperparams(cfg)
    venv = make_train_env(cfg, hp)
    try:
        envs = venv.venv.envs if hasattr(venv, "venv") else venv.envs
        mountings = [e.unwrapped.navigation_spec.mounting for e in envs]
        assert mountings == ["body", "payload", "payload"]  # env 0 the rigid design model, the others the truth
        venv.reset()
        venv.step(np.zeros((3, 2), np.float32))
    finally:
        venv.close()
    with pytest.raises(ValueError, match="design_envs = 3 of n_envs = 3; allowed: fewer than n_envs"):
        resolve_hyperparams(_config(tmp_path, "residual", truth="structural", design_envs=3, n_envs=3))
    with pytest.raises(ValueError, match="design_envs with truth = 'rigid'"):
        TrainConfig(agent="residual", design_envs=1)
    with pytest.raises(ValueError, match="design_envs = -1; allowed: an integer >= 0"):
        TrainConfig(agent="residual", truth="structural", design_envs=-1)
    ppo = TrainConfig(agent="ppo", truth="structural", design_envs=1, n_envs=2, vec_env="native")
    with pytest.raises(ValueError, match="the batched env flies one world"):
        resolve_vec_env(ppo, resolve_hyperparams(ppo))
