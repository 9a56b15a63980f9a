"""Learned agents, continued: Ray vector envs, the demo, the layering rule, rl-zoo3, training options."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from agent_helpers import SHORT, TINY, _config, _saved_ppo

import titan_env
from agents import load_policy
from agents.learned import MODELS_DIR, TrainingOptions
from agents.training import TrainConfig, resolve_hyperparams, train

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def test_ray_vec_env_matches_dummy_vec_env(local_ray):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.training.ray_vec_env import RayVecEnv

    def make():
        return gym.make(titan_env.ENV_ID, **SHORT, start="random", wind="titan")

    dummy = make_vec_env(make, n_envs=2, seed=7, vec_env_cls=DummyVecEnv)
    remote = make_vec_env(make, n_envs=2, seed=7, vec_env_cls=RayVecEnv, vec_env_kwargs={"num_cpus": 0.5})
    try:
        np.testing.assert_array_equal(remote.reset(), dummy.reset())
        rng = np.random.default_rng(0)
        n_done = 0
        for _ in range(120):  # 100-step episodes: both envs autoreset once
            actions = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
            o1, r1, d1, i1 = dummy.step(actions)
            o2, r2, d2, i2 = remote.step(actions)
            np.testing.assert_array_equal(o2, o1)
            np.testing.assert_allclose(r2, r1, rtol=1e-6)  # DummyVecEnv keeps rewards in float32, as SB3 does
            np.testing.assert_array_equal(d2, d1)
            for a, b in zip(i1, i2):
                if "terminal_observation" in a:
                    np.testing.assert_array_equal(b["terminal_observation"], a["terminal_observation"])
                    assert b["TimeLimit.truncated"] == a["TimeLimit.truncated"]
            n_done += int(d1.sum())
        assert n_done == 2
        assert remote.get_attr("spec")[0].id == titan_env.ENV_ID
        from stable_baselines3.common.monitor import Monitor

        assert remote.env_is_wrapped(Monitor) == dummy.env_is_wrapped(Monitor) == [True, True]
    finally:
        dummy.close()
        remote.close()
    remote.close()  # a second close is a no-op
    with pytest.raises(ValueError, match="env_fns is empty"):
        RayVecEnv([])
    with pytest.raises(ValueError, match="num_cpus = -1"):
        RayVecEnv([make], num_cpus=-1)


def test_train_with_ray_vec_env(tmp_path, local_ray):
    run = train(_config(tmp_path, "ppo", vec_env="ray", timesteps=64, hyperparams={**TINY, "n_epochs": 1}))
    assert yaml.safe_load((run / "config.yaml").read_text())["resolved"]["vec_env"] == "ray"
    assert json.loads((run / "agent.json").read_text())["num_timesteps"] == 64


# -- the demo --------------------------------------------------------------------------------------


def test_demo_flies_and_plots(tmp_path, capsys):
    from agents import demo

    demo.main(["--policy", "unguided", "--wind", "constant", "--out", str(tmp_path)])
    line = capsys.readouterr().out.strip()
    assert line.startswith("unguided: miss ") and line.endswith(str(tmp_path / "trajectory.png"))
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000
    flight = demo.fly("unguided", "none", seed=0)
    assert flight.info["miss_distance"] > 0 and abs(flight.positions[-1, 2]) < 1.0  # touched down
    assert flight.positions.shape == (flight.times.size, 3)
    with pytest.raises(SystemExit):
        demo.parse_args(["--policy", "no-such-policy"])
    assert "homing" in capsys.readouterr().err  # the error lists the policy names


def test_env_layer_imports_nothing_above_it():
    import subprocess
    import sys

    code = (
        "import sys, titan_env, titan_env.render, titan_env.validate; "
        "print([m for m in sys.modules if m.split('.')[0] in ('agents', 'guidance')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# -- rl-zoo3 ---------------------------------------------------------------------------------------


def test_zoo_entry_trains_the_task_train_py_trains():
    from agents.training import HYPERPARAMS_FILE, load_hyperparams

    base = {"start": "random", "wind": "titan"}
    ppo_reward = {"reward": {"touchdown_speed": 2.0}}  # PPO's heavier touchdown-speed term (hyperparams/ppo.yml)
    for agent, env_id, want in (
        ("ppo", titan_env.ENV_ID, {**base, **ppo_reward}),
        ("residual", "TitanParafoilResidual-v0", base),
    ):
        entry = load_hyperparams(HYPERPARAMS_FILE, env_id)
        written = {k: v for k, v in entry["env_kwargs"].items() if k != "residual_scale"}
        assert written == resolve_hyperparams(TrainConfig(agent=agent)).env_kwargs == want
        gym.make(titan_env.ENV_ID, **written)  # the YAML's env_kwargs are valid gym.make keywords as written


@pytest.mark.slow
def test_rl_zoo3_trains_on_the_yaml(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("rl_zoo3")
    root = Path(__file__).resolve().parents[1]  # the README's command, run from the repository root
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", titan_env.ENV_ID]
    cmd += ["--gym-packages", "titan_env", "--conf-file", "hyperparams/ppo.yml", "-n", "2048", "-f", str(tmp_path)]
    subprocess.run(cmd + ["--seed", "0", "--eval-freq", "-1"], check=True, capture_output=True, timeout=600, cwd=root)
    saved = tmp_path / "ppo" / f"{titan_env.ENV_ID}_1"
    assert (saved / f"{titan_env.ENV_ID}.zip").is_file()
    assert (saved / titan_env.ENV_ID / "vecnormalize.pkl").is_file()


# -- training options (decision interval, features, shaping) --------------------------------------


def test_training_options_resolve_from_the_yaml_and_the_config(tmp_path):
    hp = resolve_hyperparams(TrainConfig(agent="ppo"))
    assert hp.options == TrainingOptions(5, True, hp.ppo_kwargs["gamma"], 1.0)  # the ppo entry's env_wrapper
    hp = resolve_hyperparams(TrainConfig(agent="ppo", decision_interval=2, features=False, shaping_weight=0.0))
    assert hp.options.env_options() == dict(decision_interval=2, features=False, shaping_gamma=None, shaping_weight=0)
    assert resolve_hyperparams(TrainConfig(agent="residual")).options == TrainingOptions()
    bad = tmp_path / "bad.yml"
    bad.write_text("TitanParafoil-v0:\n  n_timesteps: 10\n  env_wrapper: [{some.Wrapper: {k: 2}}]\n")
    with pytest.raises(ValueError, match="env_wrapper.*with_training_options"):
        resolve_hyperparams(TrainConfig(agent="ppo", hyperparams_file=str(bad)))
    import train as train_script

    cfg = train_script.parse_args(
        [
            "--agent",
            "ppo",
            "--decision-interval",
            "3",
            "--no-features",
            "--shaping-gamma",
            "0.95",
            "--shaping-weight",
            "2",
        ]
    )
    assert (cfg.decision_interval, cfg.features, cfg.shaping_gamma, cfg.shaping_weight) == (3, False, 0.95, 2.0)
    assert train_script.parse_args(["--agent", "ppo"]).features is None  # the YAML's
    world = train_script.parse_args(["--truth", "structural", "--dispersions", "titan", "--prior-features"])
    assert (world.truth, world.dispersions, world.prior_features) == ("structural", "titan", True)
    assert train_script.parse_args([]).truth == "rigid" and train_script.parse_args([]).prior_features is False
    assert train_script.parse_args(["--truth", "structural", "--design-envs", "2"]).design_envs == 2


def test_ppo_with_options_flies_a_plain_env_holding_each_action(tmp_path):
    from titan_env.wrappers import target_features

    run = train(_config(tmp_path, "ppo", decision_interval=5, features=True, shaping_gamma=0.99, n_envs=2))
    meta = json.loads((run / "agent.json").read_text())
    assert TrainingOptions.from_meta(meta) == TrainingOptions(5, True, 0.99, 1.0)  # agent.json round trip
    record = yaml.safe_load((run / "config.yaml").read_text())
    assert (
        record["resolved"]["training_options"]["decision_interval"] == 5 and record["resolved"]["vec_env"] == "native"
    )
    env = gym.make(titan_env.ENV_ID, **SHORT)  # plain: raw 15-entry observation, one control step per step
    policy = load_policy("ppo", env, path=run)
    obs, _ = env.reset(seed=1)
    policy.reset()
    observations, actions = [], []
    for _ in range(11):
        action, _ = policy.predict(obs)
        observations.append(obs)
        actions.append(action)
        obs, *_ = env.step(action)

    def decide(o):  # what the model itself says on the features of a raw observation
        return policy.model.predict(policy.normalize(target_features(o)), deterministic=True)[0]

    for start in (0, 5, 10):  # decisions at calls 0, 5, 10; held in between
        np.testing.assert_allclose(actions[start], decide(observations[start]), atol=1e-6)
    for i in range(1, 5):
        np.testing.assert_array_equal(actions[i], actions[0])
        np.testing.assert_array_equal(actions[5 + i], actions[5])
    assert not np.allclose(decide(observations[4]), actions[0])  # a new decision would have differed
    policy.reset()  # a new episode decides at once
    np.testing.assert_allclose(policy.predict(observations[3])[0], decide(observations[3]), atol=1e-6)
    policy.predict(observations[4])
    a, _ = policy.predict(observations[7], episode_start=np.array([True]))
    np.testing.assert_allclose(a, decide(observations[7]), atol=1e-6)
    with pytest.raises(ValueError, match=r"allowed: \(15,\)"):
        policy.predict(target_features(observations[0]))  # features are computed by the policy, not passed in


def test_agent_json_without_training_options_still_loads(tmp_path):
    _saved_ppo(tmp_path)  # agent.json without the option keys, as before they existed
    policy = load_policy("ppo", None, path=tmp_path)
    assert policy.options == TrainingOptions() and policy.raw_dim == 15
    old = MODELS_DIR / "candidates" / "residual_plan_once"  # an agent.json without the option keys
    meta = json.loads((old / "agent.json").read_text())
    assert not set(meta) & {"decision_interval", "features"}  # it predates them
    env = gym.make(titan_env.ENV_ID, **SHORT)
    residual = load_policy("residual", env, path=str(old), prior="unguided")
    obs, _ = env.reset(seed=0)
    assert residual.predict(obs)[0].shape == (2,)
    (tmp_path / "agent.json").write_text(json.dumps({"agent": "ppo", "obs_dim": 15, "decision_interval": 0}))
    with pytest.raises(ValueError, match="decision_interval = 0"):
        load_policy("ppo", None, path=tmp_path)
