"""Learned agents: the residual wrapper, tiny learn() runs, save/load round trips, resume, errors.

Everything runs on short episodes (max_time = 10 s, 100 steps) and tiny rollouts to stay fast.
"""

from __future__ import annotations

import json
import math
import shlex

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import titan_env
from agents import available_policies, load_policy, register_policy
from agents.learned import MODELS_DIR, LearnedResidualPolicy, TrainingOptions, load_vec_normalize, save_agent
from agents.residual import ResidualWrapper, compose_action
from agents.training import ScenarioCycle, TrainConfig, parse_assignments, resolve_hyperparams, resume_files, train
from agents.training.residual_ppo import critic_parameters, make_residual_ppo, warm_up_critic

torch.set_num_threads(1)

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


# -- the wrapper -----------------------------------------------------------------------------------


def test_wrapper_appends_prior_action_and_resets_prior():
    prior = HeadingPrior()
    env = ResidualWrapper(gym.make(titan_env.ENV_ID, **SHORT), prior, residual_scale=0.5)
    assert env.observation_space.shape == (17,)
    obs, _ = env.reset(seed=0)
    assert prior.resets == 1 and prior.starts == [True]
    raw = obs[:15]
    np.testing.assert_array_equal(obs[15:], prior.predict(raw)[0])
    obs2, _, _, _, info = env.step(np.array([0.4, -2.0]))  # the residual is clipped to [-1, 1]
    np.testing.assert_allclose(
        info["applied_action"], np.clip(info["prior_action"] + 0.5 * np.array([0.4, -1.0]), -1, 1), atol=1e-6
    )
    assert prior.starts[-1] is False
    env.reset(seed=1)
    assert prior.resets == 2 and prior.starts[-1] is True
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))


def test_compose_action_clips():
    np.testing.assert_allclose(compose_action(np.array([0.9, -0.9]), np.array([1.0, -1.0]), 0.5), [1.0, -1.0])
    np.testing.assert_allclose(compose_action(np.array([[0.0, 0.2]]), np.array([[5.0, 0.0]]), 0.1), [[0.1, 0.2]])


def test_fresh_residual_reproduces_prior_exactly(tmp_path):
    env = _vec_residual(HeadingPrior())
    model = make_residual_ppo(env, n_steps=64, batch_size=32, seed=0)
    assert model.policy.log_std.detach().numpy() == pytest.approx([-3.0, -3.0])
    obs = env.reset()
    n_pulled = 0
    for _ in range(60):
        residual, _ = model.predict(obs, deterministic=True)
        assert np.all(residual == 0.0)
        obs, _, _, infos = env.step(residual)
        np.testing.assert_array_equal(infos[0]["applied_action"], infos[0]["prior_action"])
        n_pulled += int(np.any(infos[0]["prior_action"] > -1.0))
    assert n_pulled > 0  # the prior actually steered
    # and so does the saved agent composed with a fresh prior, on raw observations
    save_agent(
        tmp_path,
        model,
        env,
        {
            "agent": "residual",
            "obs_dim": 17,
            "normalize": True,
            "residual_scale": 0.5,
            "prior": "test-heading",
            "prior_kwargs": {},
        },
    )
    raw_env = gym.make(titan_env.ENV_ID, **SHORT, start="random")
    policy = load_policy("residual", raw_env, path=tmp_path)
    assert isinstance(policy, LearnedResidualPolicy) and isinstance(policy.prior, HeadingPrior)
    ref = HeadingPrior()
    o, _ = raw_env.reset(seed=5)
    policy.reset()
    for t in range(40):
        a, _ = policy.predict(o, episode_start=np.array([t == 0]))
        np.testing.assert_array_equal(a, ref.predict(o)[0])
        o, *_ = raw_env.step(a)
    assert policy.prior.starts[0] is True and policy.prior.resets == 1


# -- training --------------------------------------------------------------------------------------


@pytest.mark.parametrize("agent", ["ppo", "residual"])
def test_tiny_learn_writes_a_loadable_run(tmp_path, agent):
    warm = {"critic_warmup_steps": 64, "critic_warmup_epochs": 1} if agent == "residual" else {}
    cfg = _config(
        tmp_path, agent, timesteps=256, eval_freq=128, eval_episodes=1, checkpoint_freq=128, tensorboard=True, **warm
    )
    run = train(cfg)
    assert run.name.startswith(f"{agent}_s0_")
    for f in (
        "config.yaml",
        "model.zip",
        "vecnormalize.pkl",
        "agent.json",
        "eval/evaluations.npz",
        "best/model.zip",
        "checkpoints/rl_model_256_steps.zip",
        "checkpoints/rl_model_vecnormalize_256_steps.pkl",
    ):
        assert (run / f).is_file(), f
    assert any((run / "logs").glob("events.out.tfevents*")) and (run / "logs" / "progress.csv").is_file()
    record = yaml.safe_load((run / "config.yaml").read_text())
    assert record["train_config"]["agent"] == agent and record["hyperparams"]["n_steps"] == 64
    assert record["resolved"]["env_kwargs"]["start"] == "random" and record["resolved"]["env_kwargs"]["wind"] == "titan"
    assert set(record["resolved"]["train_seeds"]).isdisjoint(record["resolved"]["eval_seeds"])
    meta = json.loads((run / "agent.json").read_text())
    # the ppo entry of hyperparams/ppo.yml trains on the target-relative features (10), the residual on obs + prior
    assert meta["num_timesteps"] == 256 and meta["obs_dim"] == (17 if agent == "residual" else 10)
    env = gym.make(titan_env.ENV_ID, **SHORT)
    policy = load_policy(agent, env, path=run)
    obs, _ = env.reset(seed=0)
    a, _ = policy.predict(obs)
    assert a.shape == (2,) and np.all(np.abs(a) <= 1)
    batch, _ = policy.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 2)


def test_save_load_round_trip_is_exact(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make(titan_env.ENV_ID, **SHORT, start="random")]))
    model = PPO("MlpPolicy", venv, seed=0, **TINY)
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default one writes under /tmp
    model.learn(128)
    save_agent(tmp_path, model, venv, {"agent": "ppo", "obs_dim": 15, "normalize": True})
    obs = np.stack([venv.get_original_obs()[0]] + [venv.observation_space.sample() * 1e-2 for _ in range(7)])
    venv.training = False
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    loaded = load_policy("ppo", None, path=tmp_path / "model.zip")
    got, _ = loaded.predict(obs)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(loaded.vec_normalize.obs_rms.mean, venv.obs_rms.mean)
    assert loaded.vec_normalize.training is False


def test_resume_continues_timesteps_and_statistics(tmp_path):
    first = train(_config(tmp_path, "ppo", timesteps=128, checkpoint_freq=64))
    ckpt, vn_path = resume_files(first)
    assert ckpt.name == "rl_model_128_steps.zip" and vn_path.is_file()
    count_before = load_vec_normalize(vn_path).obs_rms.count
    second = train(_config(tmp_path, "ppo", timesteps=256, resume=str(first)))
    assert second != first
    assert json.loads((second / "agent.json").read_text())["num_timesteps"] == 256
    assert yaml.safe_load((second / "config.yaml").read_text())["resumed_from"] == str(ckpt)
    assert load_vec_normalize(second / "vecnormalize.pkl").obs_rms.count > count_before
    with pytest.raises(ValueError, match="'ppo' run"):
        train(_config(tmp_path, "residual", timesteps=256, resume=str(ckpt)))


def test_critic_warm_up_changes_only_the_critic():
    env = _vec_residual(HeadingPrior(), n_envs=2)
    model = make_residual_ppo(env, n_steps=64, batch_size=32, seed=0)
    critic = {id(p) for p in critic_parameters(model.policy)}
    before = {n: p.detach().clone() for n, p in model.policy.named_parameters()}
    losses = warm_up_critic(model, n_steps=120, epochs=3)  # > 100-step episodes: truncation bootstraps
    assert len(losses) == 3 and all(np.isfinite(losses))
    assert model.num_timesteps == 0
    for n, p in model.policy.named_parameters():
        changed = not torch.equal(before[n], p.detach())
        assert changed == (id(p) in critic), n
    assert np.all(model.predict(env.reset(), deterministic=True)[0] == 0.0)


def test_scenario_cycle_repeats_after_rewind():
    env = ScenarioCycle(gym.make(titan_env.ENV_ID, wind="titan"), [(1.0, 1.0), (0.8, 1.0)])
    o1, _ = env.reset()
    o2, _ = env.reset(seed=123)  # its own seed is ignored
    np.testing.assert_allclose(o2[:3], 0.8 * o1[:3], rtol=1e-6)
    env.rewind()
    np.testing.assert_array_equal(env.reset()[0], o1)


# -- errors ----------------------------------------------------------------------------------------


def test_load_missing_and_corrupt_files(tmp_path):
    missing = tmp_path / "nothing"
    with pytest.raises(FileNotFoundError, match="nothing"):
        load_policy("ppo", None, path=missing)
    d = tmp_path / "agent"
    d.mkdir()
    with pytest.raises(FileNotFoundError, match="agent.json"):
        load_policy("ppo", None, path=d)
    (d / "agent.json").write_text(json.dumps({"agent": "ppo", "obs_dim": 15, "normalize": True}))
    with pytest.raises(FileNotFoundError, match="vecnormalize.pkl"):
        load_policy("ppo", None, path=d)
    (d / "vecnormalize.pkl").write_bytes(b"\x80\x04 not a pickle")
    with pytest.raises(ValueError, match="vecnormalize.pkl.*VecNormalize"):
        load_policy("ppo", None, path=d)
    (d / "vecnormalize.pkl").unlink()
    (d / "agent.json").write_text(json.dumps({"agent": "ppo", "obs_dim": 15, "normalize": False}))
    (d / "model.zip").write_bytes(b"PK\x03\x04 garbage, not a zip")
    with pytest.raises(ValueError, match=r"model\.zip.*SB3 PPO model"):
        load_policy("ppo", None, path=d)
    with pytest.raises(ValueError, match="'ppo' agent; expected a 'residual'"):
        load_policy("residual", None, path=d)
    (d / "agent.json").write_text("{not json")
    with pytest.raises(ValueError, match="agent.json"):
        load_policy("ppo", None, path=d)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"agent": "sac"}, "agent = 'sac'"),
        ({"timesteps": -5}, "timesteps = -5"),
        ({"timesteps": 0}, "timesteps = 0"),
        ({"seed": -1}, "seed = -1"),
        ({"n_envs": 0}, "n_envs = 0"),
        ({"wind": "gale"}, "wind = 'gale'"),
        ({"start": "anywhere"}, "start = 'anywhere'"),
        ({"residual_scale": 0.0}, "residual_scale = 0.0"),
        ({"agent": "ppo", "critic_warmup_steps": 64}, "critic_warmup_steps"),
        ({"eval_freq": -1}, "eval_freq = -1"),
        ({"vec_env": "mpi"}, "vec_env = 'mpi'"),
        ({"torch_threads": 0}, "torch_threads = 0"),
        ({"agent": "ppo", "decision_interval": 0}, "decision_interval = 0"),
        ({"agent": "ppo", "features": "yes"}, "features = 'yes'"),
        ({"agent": "ppo", "shaping_gamma": 1.5}, "shaping_gamma = 1.5"),
        ({"agent": "ppo", "shaping_weight": -1.0}, "shaping_weight = -1.0"),
        ({"agent": "residual", "decision_interval": 5}, "only for agent 'ppo'"),
    ],
)
def test_config_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig(**kw)


def test_hyperparams_resolution_and_errors(tmp_path):
    hp = resolve_hyperparams(TrainConfig(agent="residual", n_envs=3, timesteps=1000, hyperparams={"n_steps": 32}))
    assert (hp.n_envs, hp.n_timesteps, hp.ppo_kwargs["n_steps"]) == (3, 1000, 32)
    assert hp.ppo_kwargs["policy_kwargs"]["log_std_init"] == -3 and hp.residual_scale == 0.5
    assert hp.normalize["norm_reward"] is True and hp.normalize["gamma"] == hp.ppo_kwargs["gamma"]
    assert hp.env_kwargs == {"wind": "titan", "start": "random"}
    ppo = resolve_hyperparams(TrainConfig(agent="ppo"))
    assert ppo.n_timesteps > 0 and "residual_scale" not in ppo.env_kwargs
    with pytest.raises(ValueError, match="unknown hyperparameter.*learning_rat"):
        resolve_hyperparams(TrainConfig(agent="ppo", hyperparams={"learning_rat": 1e-3}))
    with pytest.raises(ValueError, match="unknown option"):
        resolve_hyperparams(TrainConfig(agent="ppo", env_kwargs={"gravity": 1.0}))
    with pytest.raises(FileNotFoundError, match="nope.yml"):
        resolve_hyperparams(TrainConfig(hyperparams_file=str(tmp_path / "nope.yml")))
    with pytest.raises(ValueError, match="not a registered policy.*unguided"):
        train(TrainConfig(agent="residual", prior="no-such-prior", out=str(tmp_path)))
    assert not any(tmp_path.iterdir())  # nothing written for a rejected run
    assert parse_assignments(["a=1e-4", "b=null", "c={x: 1}"], "--x") == {"a": 1e-4, "b": None, "c": {"x": 1}}
    with pytest.raises(ValueError, match="key=value"):
        parse_assignments(["oops"], "--hyperparams")


def test_train_script_end_to_end(tmp_path, capsys):
    import train as train_script

    rc = train_script.main(
        [
            "--agent",
            "residual",
            "--prior",
            "unguided",
            "--timesteps",
            "64",
            "--n-envs",
            "1",
            "--hyperparams",
            "n_steps=64",
            "batch_size=64",
            "n_epochs=1",
            "--env-kwarg",
            "max_time=5",
            "--eval-freq",
            "0",
            "--checkpoint-freq",
            "0",
            "--no-progress-bar",
            "--no-tensorboard",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    run, command = capsys.readouterr().out.strip().splitlines()[-2:]
    assert json.loads((tmp_path / run.split("/")[-1] / "agent.json").read_text())["prior"] == "unguided"
    # the last line is the command that evaluates this run, with flags evaluate.py accepts
    prefix = "evaluate it with: python evaluate.py "
    assert command.startswith(prefix)
    import evaluate

    args = evaluate.parse_args(shlex.split(command[len(prefix) :]))
    assert args.policies == run and args.wind == "titan" and args.out == f"{run}/evaluation"
    assert train_script.main(["--agent", "residual", "--prior", "nope", "--out", str(tmp_path)]) == 2
    assert "not a registered policy" in capsys.readouterr().err
    assert "residual" in available_policies() and "ppo" in available_policies()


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


def test_load_policy_accepts_the_files_of_an_agent_directory(tmp_path):
    model = _saved_ppo(tmp_path)
    obs = np.zeros(15, np.float32)
    expected = load_policy("ppo", None, path=tmp_path).predict(obs)[0]
    for name in ("agent.json", "model.zip", "vecnormalize.pkl"):
        policy = load_policy("ppo", None, path=tmp_path / name)
        np.testing.assert_array_equal(policy.predict(obs)[0], expected)
    assert policy.model.observation_space == model.observation_space
    (tmp_path / "notes.txt").write_text("not an agent file")
    with pytest.raises(ValueError, match=r"notes\.txt.*is a file but not one of.*agent\.json"):
        load_policy("ppo", None, path=tmp_path / "notes.txt")


def test_normalize_false_beside_a_vecnormalize_pickle_is_an_error(tmp_path):
    _saved_ppo(tmp_path)
    (tmp_path / "agent.json").write_text(json.dumps({"agent": "ppo", "obs_dim": 15, "normalize": False}))
    with pytest.raises(ValueError, match=r'"normalize": false but .*vecnormalize\.pkl is present'):
        load_policy("ppo", None, path=tmp_path)
    (tmp_path / "vecnormalize.pkl").unlink()  # consistent again: a model trained without normalisation
    assert load_policy("ppo", None, path=tmp_path).vec_normalize is None
    (tmp_path / "agent.json").write_text(json.dumps({"agent": "ppo", "obs_dim": 15, "normalize": "no"}))
    with pytest.raises(ValueError, match="'normalize' = 'no'; allowed: true or false"):
        load_policy("ppo", None, path=tmp_path)


def test_training_names_still_importable_from_agents():
    import agents
    from agents.training import residual_ppo

    assert agents.make_residual_ppo is residual_ppo.make_residual_ppo
    assert agents.warm_up_critic is residual_ppo.warm_up_critic
    with pytest.raises(AttributeError, match="no_such_name"):
        agents.no_such_name  # noqa: B018


def test_native_vec_env_trains_ppo_or_says_it_is_not_available(tmp_path):
    from agents.training.envs import _native_available

    cfg = _config(tmp_path, "ppo", vec_env="native", n_envs=2)
    if not _native_available():  # before titan_env.vector and agents.vec_adapter land
        with pytest.raises(ValueError, match="vec_env = 'native'.*not available yet.*allowed now: 'auto'"):
            train(cfg)
        assert not (tmp_path / "runs").exists()  # refused before anything was written
        return
    run = train(cfg)
    assert yaml.safe_load((run / "config.yaml").read_text())["resolved"]["vec_env"] == "native"
    assert json.loads((run / "agent.json").read_text())["num_timesteps"] == 128
    with pytest.raises(ValueError, match="vec_env = 'native' with agent = 'residual'; allowed: only for 'ppo'"):
        train(_config(tmp_path, "residual", vec_env="native"))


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

    for agent, env_id in (("ppo", titan_env.ENV_ID), ("residual", "TitanParafoilResidual-v0")):
        entry = load_hyperparams(HYPERPARAMS_FILE, env_id)
        written = {k: v for k, v in entry["env_kwargs"].items() if k != "residual_scale"}
        assert (
            written == resolve_hyperparams(TrainConfig(agent=agent)).env_kwargs == {"start": "random", "wind": "titan"}
        )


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
    meta = json.loads((MODELS_DIR / "residual" / "agent.json").read_text())
    assert not set(meta) & {"decision_interval", "features"}  # the shipped residual predates them
    env = gym.make(titan_env.ENV_ID, **SHORT)
    residual = load_policy("residual", env, prior="unguided")
    obs, _ = env.reset(seed=0)
    assert residual.predict(obs)[0].shape == (2,)
    (tmp_path / "agent.json").write_text(json.dumps({"agent": "ppo", "obs_dim": 15, "decision_interval": 0}))
    with pytest.raises(ValueError, match="decision_interval = 0"):
        load_policy("ppo", None, path=tmp_path)
