"""The classical homing / energy-management guidance law."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import agents
import titan_env  # noqa: F401
from agents.homing import HomingParams, HomingPolicy
from titan_env.scenarios import paper_cells


def _fly(env, policy, r0=1.0, v0=1.0, seed=0) -> dict:
    obs, _ = env.reset(seed=seed, options={"r0_scale": r0, "v0_scale": v0})
    if hasattr(policy, "reset"):
        policy.reset()
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            assert terminated, "no touchdown"
            return info


@pytest.fixture(scope="module")
def still_env():
    return gym.make("TitanParafoil-v0", wind="none")


def test_registered_and_acts_in_the_action_space(still_env):
    assert "homing" in agents.available_policies()
    policy = agents.load_policy("homing", still_env)
    obs, _ = still_env.reset(seed=0)
    action, state = policy.predict(obs)
    assert action.shape == (2,) and action.dtype == np.float32 and state is None
    assert still_env.action_space.contains(action)
    batch, _ = policy.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 2) and np.allclose(batch[0], action)


def test_nominal_still_air_lands_close(still_env):
    info = _fly(still_env, HomingPolicy(still_env))
    assert info["miss_distance"] < 10.0


def test_beats_unguided_on_every_paper_cell(still_env):
    homing, unguided = HomingPolicy(still_env), agents.load_policy("unguided", still_env)
    for r0, v0 in paper_cells():
        h = _fly(still_env, homing, r0, v0)["miss_distance"]
        u = _fly(still_env, unguided, r0, v0)["miss_distance"]
        assert h < u, (r0, v0, h, u)
        assert h < 15.0, (r0, v0, h)


def test_deterministic_given_seed():
    env = gym.make("TitanParafoil-v0", wind="titan")
    policy = HomingPolicy(env)
    a = _fly(env, policy, seed=3)["miss_distance"]
    b = _fly(env, policy, seed=3)["miss_distance"]
    assert a == b and math.isfinite(a)


def test_parameters_are_validated():
    with pytest.raises(ValueError, match="turn_radius"):
        HomingParams(turn_radius=-1.0)
    with pytest.raises(ValueError, match="unknown HomingPolicy option"):
        HomingPolicy(None, radius=3.0)
    assert HomingPolicy(None, turn_radius=30.0).params.turn_radius == 30.0
