"""The single env's steps pinned: observations, rewards, flags and infos of seeded rollouts in several
configurations against a recorded file (``tests/data/env_steps.npz``).

The flags and the array shapes must match exactly, the numbers within ``RTOL`` / ``ATOL``. On the
machine that made the record a change of the step's code reproduced it bit for bit; another build
of numpy, numba or the C library's math may round an exp or a sine differently by an ulp (1e-16
relative), and the flight's state carries such an offset along without growing it by more than a
few orders of magnitude over these at most 300 stable steps, far inside 1e-9. A change of what the
step computes moves the numbers by far more. Remake the record only on purpose, when the env's
behaviour is meant to change: ``python -m tests.test_env_steps --write``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import titan_env  # noqa: F401  (registers the env id)
from titan_physics.dispersions import Dispersions

RECORD = Path(__file__).resolve().parent / "data" / "env_steps.npz"
RTOL, ATOL = 1e-9, 1e-9  # see the module docstring

#: name: (gym.make keywords, seed, steps). Episodes reset (without a seed) when they end, so the
#: rollouts cross touchdowns and resets.
CASES = {
    "titan": ({}, 0, 300),  # past the wind's first block of white noise (TitanWind.NOISE_BLOCK = 256 rows)
    "titan_estimate": ({"wind_estimate_noise": 0.05, "r0_scale": 0.1}, 6, 200),
    "titan_low": ({"r0_scale": 0.1}, 1, 200),
    "titan_random_start": ({"start": "random", "r0_scale": 0.15}, 7, 200),
    "constant_estimate": ({"wind": "constant", "wind_estimate_noise": 0.1, "r0_scale": 0.1}, 1, 200),
    "shear_truncated": ({"wind": "shear", "max_time": 5.0}, 2, 120),
    "still": ({"wind": "none", "r0_scale": 0.1}, 3, 200),
    "dispersed_nav": (
        {
            "r0_scale": 0.1,
            "dispersions": Dispersions(force=0.1, wind=0.2, nav_position=0.5, nav_velocity=0.05, nav_attitude=0.01),
        },
        4,
        200,
    ),
    "structural_nav": ({"truth": "structural-nav", "r0_scale": 0.1}, 5, 120),
}

#: info keys recorded per step (NaN where a step's info lacks the key).
VECTOR_KEYS = ("position_enu", "velocity_enu", "wind_enu")
SCALAR_KEYS = ("time", "miss_distance", "touchdown_speed", "control_effort", "upwind_heading_error")


def rollout(kwargs: dict, seed: int, steps: int) -> dict[str, np.ndarray]:
    """The arrays of one case: obs (steps + resets, obs_dim), reward, terminated, truncated and the info
    keys, one row per step, with actions drawn from a fixed generator (float32, as the action space's)."""
    env = gym.make("TitanParafoil-v0", **kwargs)
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, 2)).astype(np.float32)
    out = {"obs": [], "reset_obs": [obs], "reward": [], "terminated": [], "truncated": []}
    out |= {k: [] for k in VECTOR_KEYS + SCALAR_KEYS}
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        assert type(r) is float and type(term) is bool and type(trunc) is bool
        out["obs"].append(obs)
        out["reward"].append(r)
        out["terminated"].append(term)
        out["truncated"].append(trunc)
        for k in VECTOR_KEYS:
            out[k].append(info.get(k, np.full(3, np.nan)))
        for k in SCALAR_KEYS:
            out[k].append(info.get(k, np.nan))
        if term or trunc:
            obs, _ = env.reset()
            out["reset_obs"].append(obs)
    return {k: np.array(v) for k, v in out.items()}


def record() -> dict[str, np.ndarray]:
    return {f"{name}/{k}": v for name, case in CASES.items() for k, v in rollout(*case).items()}


@pytest.mark.parametrize("name", list(CASES))
def test_steps_reproduce_the_record(name):
    recorded = np.load(RECORD)
    got = rollout(*CASES[name])
    assert got["terminated"].any() or got["truncated"].any() or name == "titan", "the case never ended an episode"
    for k, v in got.items():
        want = recorded[f"{name}/{k}"]
        assert v.dtype == want.dtype and v.shape == want.shape, (name, k)
        if v.dtype == bool:
            np.testing.assert_array_equal(v, want, err_msg=f"{name}: {k}")
        else:
            np.testing.assert_allclose(v, want, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=f"{name}: {k}")


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("bad", [(np.nan, 0.0), (0.0, -np.inf)])
def test_a_non_finite_action_raises_and_steps_nothing(dtype, bad):
    """A NaN or inf action (of the action space's dtype or float64) raises ValueError naming it; the
    episode is left as it was and goes on as if the bad action had never been given."""
    env, ref = gym.make("TitanParafoil-v0"), gym.make("TitanParafoil-v0")
    env.reset(seed=3), ref.reset(seed=3)
    env.step(np.array([0.1, 0.2], dtype)), ref.step(np.array([0.1, 0.2], dtype))
    with pytest.raises(ValueError, match=r"contains NaN or inf; allowed: finite values in \[-1, 1\]"):
        env.step(np.array(bad, dtype))
    assert env.unwrapped.time == ref.unwrapped.time
    for got, want in zip(env.step(np.array([-0.3, 0.4], dtype)), ref.step(np.array([-0.3, 0.4], dtype))):
        if isinstance(got, dict):
            assert got.keys() == want.keys() and all(np.array_equal(got[k], want[k]) for k in got)
        else:
            np.testing.assert_array_equal(got, want)


def test_a_titan_wind_read_ahead_of_the_env_raises_as_its_velocity_does():
    """The step's compiled Titan wind sample refuses a time before the model's last call, as
    ``TitanWind.velocity`` does (a user read the hidden wind ahead of the flight)."""
    env = gym.make("TitanParafoil-v0")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    env.unwrapped.wind_model.velocity(50.0, np.zeros(3))
    with pytest.raises(ValueError, match=r"TitanWind.velocity called with t = 0.2 before the previous call's t = 50.0"):
        env.step(np.zeros(2, np.float32))


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python -m tests.test_env_steps --write   (remakes tests/data/env_steps.npz)")
    RECORD.parent.mkdir(exist_ok=True)
    np.savez_compressed(RECORD, **record())
    print(f"wrote {RECORD}")
