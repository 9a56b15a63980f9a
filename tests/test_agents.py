"""Learned agents: the residual wrapper, tiny learn() runs, save/load round trips, resume, errors.

Everything runs on short episodes (max_time = 10 s, 100 steps) and tiny rollouts to stay fast.
"""

from __future__ import annotations

import json
import shlex

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from agent_helpers import SHORT, TINY, HeadingPrior, _config, _saved_ppo, _vec_residual

import titan_env
from agents import available_policies, load_policy
from agents.learned import LearnedResidualPolicy, load_vec_normalize, save_agent
from agents.residual import ResidualWrapper, compose_action
from agents.training import ScenarioCycle, TrainConfig, parse_assignments, resolve_hyperparams, resume_files, train
from agents.training.residual_ppo import critic_parameters, make_residual_ppo, warm_up_critic

torch.set_num_threads(1)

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
    # the prior's episode statistics pass through (the evaluation records an expert prior's plans)
    # a fresh residual corrects nothing; this prior keeps no statistics of its own
    assert policy.last_episode_stats == {"correction_mean": 0.0, "correction_max": 0.0}
    policy.prior.last_episode_stats = {"plans": 3, "plan_times_s": [0.1]}
    stats = policy.last_episode_stats
    assert stats == {"plans": 3, "plan_times_s": [0.1], "correction_mean": 0.0, "correction_max": 0.0}
    # a residual that corrects: the measure follows the applied action, not the raw residual
    torch.nn.init.constant_(policy.model.policy.action_net.bias, 0.2)  # residual 0.2 -> 0.1 on the brakes
    policy.reset()
    o, _ = raw_env.reset(seed=6)
    for t in range(10):
        a, _ = policy.predict(o, episode_start=np.array([t == 0]))
        o, *_ = raw_env.step(a)
    stats = policy.last_episode_stats
    assert 0.0 < stats["correction_mean"] <= stats["correction_max"] <= 0.1 + 1e-6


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
    dr = resolve_hyperparams(TrainConfig(agent="ppo", dispersions="titan", env_kwargs={"reward": {"miss": 2.0}}))
    assert dr.env_kwargs == {"wind": "titan", "start": "random", "dispersions": "titan", "reward": {"miss": 2.0}}
    with pytest.raises(ValueError, match=r"dispersions = 'titanic' is unknown; allowed: \['none', 'titan'\]"):
        TrainConfig(agent="ppo", dispersions="titanic")
    both = resolve_hyperparams(TrainConfig(agent="residual", dispersions="titan", truth="structural"))
    assert both.env_kwargs["truth"] == "structural" and both.env_kwargs["dispersions"] == "titan"
    assert "truth" not in resolve_hyperparams(TrainConfig(agent="ppo")).env_kwargs  # rigid: as before
    with pytest.raises(ValueError, match=r"truth = 'stuctural' is unknown; allowed: \['rigid', 'multibody'"):
        TrainConfig(agent="ppo", truth="stuctural")
    from agents.training import evaluate_command

    cmd = evaluate_command("runs/r", TrainConfig(agent="residual", dispersions="titan", truth="structural"))
    assert "--wind titan --dispersions titan --truth structural --seeds 3" in cmd  # the world it trained in
    assert "--truth" not in evaluate_command("runs/r", TrainConfig(agent="residual"))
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


# -- typed policy presets --------------------------------------------------------------------------


def test_named_policies_are_typed_settings_in_one_table():
    import dataclasses

    from agents.expert import IDENTIFICATION_PRIORS, ExpertSettings
    from agents.presets import EXPERT_PRESETS, POLICIES
    from titan_physics.dispersions import DISPERSION_PRESETS, IDENTIFIABLE

    assert sorted(POLICIES) == [p for p in available_policies() if p in POLICIES]
    for name, spec in POLICIES.items():
        assert dataclasses.is_dataclass(spec.settings) and not isinstance(spec.settings, type), name
        assert callable(spec.builder()), name
    s = EXPERT_PRESETS["expert-identify"]
    assert s == dataclasses.replace(
        ExpertSettings(), identify="all", measurement_std=(1e-3, 1e-2, 1e-3), innovation_gate=100.0
    )
    assert s.identify == IDENTIFIABLE
    # the expert's own prior has the numbers the simulator's "titan" dispersions have, in its own table
    for n in IDENTIFIABLE:
        assert IDENTIFICATION_PRIORS["titan"].sigma(n) == DISPERSION_PRESETS["titan"].sigma(n), n


def test_load_policy_checks_option_names_and_types_listing_the_fields():
    from agents import policy_settings

    with pytest.raises(
        ValueError, match=r"unknown option\(s\) \['turn_radiuss'\] of HomingParams; allowed: .*turn_radius"
    ):
        load_policy("homing", None, turn_radiuss=30.0)
    with pytest.raises(ValueError, match=r"HomingParams.turn_radius = '30'; allowed: float \| None"):
        load_policy("homing", None, turn_radius="30")
    with pytest.raises(ValueError, match=r"ExpertSettings.replan_iterations = 2.5; allowed: int"):
        policy_settings("expert", replan_iterations=2.5)
    with pytest.raises(ValueError, match=r"unknown option.*of NoSettings; allowed: none"):
        load_policy("unguided", None, gain=1.0)
    assert load_policy("homing", None, turn_radius=30).params.turn_radius == 30
    assert policy_settings("expert-identify", identify=["Cn_da"]).identify == ("Cn_da",)
