"""A training run: ``train(TrainConfig(...)) -> run_dir``, what ``train.py`` calls.

A run directory ``<out>/<agent>_s<seed>_<YYYYmmdd-HHMMSS>/`` holds:

======================== ===================================================================
path                     content
======================== ===================================================================
``config.yaml``          the TrainConfig, the resolved hyperparameters, seeds and versions
``model.zip`` ...        the final agent (``model.zip``, ``vecnormalize.pkl``, ``agent.json``;
                         loadable with ``load_policy(agent, env, path=run_dir)``)
``best/``                the agent with the best evaluation return so far (same three files)
``checkpoints/``         ``rl_model_<N>_steps.zip`` + ``rl_model_vecnormalize_<N>_steps.pkl``
``eval/evaluations.npz`` EvalCallback's record (timesteps, episode returns and lengths)
``logs/``                ``progress.csv`` and TensorBoard events (SB3's scalars and the
                         touchdown miss distance and speed)
======================== ===================================================================

Training envs: ``TitanParafoil-v0`` with ``start="random"`` and ``wind="titan"`` (defaults),
``n_envs`` of them (``vec_env``: SubprocVecEnv, DummyVecEnv for one, or Ray actors), seeded
``seed + i``; VecNormalize on observations and rewards. Evaluation env: the paper's 13 sensitivity
cells (``start="nominal"`` with r0_scale/v0_scale per episode, :class:`ScenarioCycle`), episode j of
every evaluation seeded ``EVAL_SEED + j`` (disjoint from the training seeds, the same scenarios at
every evaluation and for both agents), rewards unnormalised.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import re
import shlex
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

from titan_env import scenarios

from ..learned import META_FILE, VECNORM_FILE, save_agent
from ..registry import available_policies
from .config import EVAL_SEED, Hyperparams, TrainConfig, resolve_hyperparams
from .envs import make_eval_env, make_train_env, resolve_vec_env
from .residual_ppo import build_model, warm_up_critic

logger = logging.getLogger(__name__)


# -- records --------------------------------------------------------------------------------------


def run_logger(directory: Path, tensorboard: bool, verbose: int):
    """SB3 logger writing ``progress.csv`` (and TensorBoard events, and stdout when verbose) in
    ``directory``."""
    from stable_baselines3.common.logger import configure

    formats = ["csv"] + (["tensorboard"] if tensorboard else []) + (["stdout"] if verbose else [])
    return configure(str(directory), formats)


def agent_meta(config: TrainConfig, hp: Hyperparams, model) -> dict:
    meta = {
        "agent": config.agent,
        "env_id": config.env_id,
        "obs_dim": int(model.observation_space.shape[0]),
        "normalize": hp.normalize is not None,
        "num_timesteps": int(model.num_timesteps),
        "env_kwargs": _plain(hp.env_kwargs),
        **_plain(hp.options.as_dict()),
    }
    if config.agent == "residual":
        meta.update(residual_scale=hp.residual_scale, prior=config.prior, prior_kwargs=_plain(config.prior_kwargs))
    return meta


def _plain(obj):
    """``obj`` with anything that YAML/JSON cannot hold as plain data written as its repr."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if obj is None or isinstance(obj, bool):
        return obj
    for t in (int, float, str):  # subclasses (TorchVersion, IntEnum...) as the plain type
        if isinstance(obj, t):
            return t(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return repr(obj)


# -- resuming -------------------------------------------------------------------------------------

_CKPT = re.compile(r"^rl_model_(\d+)_steps\.zip$")


def resume_files(path) -> tuple[Path, Path]:
    """(model zip, VecNormalize pickle) to resume from ``path``: a checkpoint zip
    (``rl_model_<N>_steps.zip``), a saved agent's ``model.zip``, a directory of checkpoints, or a
    run directory (its latest checkpoint, else its final ``model.zip``). The pickle may not exist
    (runs without normalisation)."""
    p = Path(path)
    if p.is_dir():
        for d in (p / "checkpoints", p):
            ckpts = sorted((int(m.group(1)), f) for f in d.glob("rl_model_*_steps.zip") if (m := _CKPT.match(f.name)))
            if ckpts:
                p = ckpts[-1][1]
                break
        else:
            p = p / "model.zip"
    if not p.is_file():
        raise FileNotFoundError(
            f"{p} not found; expected a checkpoint rl_model_<N>_steps.zip, a model.zip, or a run "
            "directory holding them (resume)"
        )
    m = _CKPT.match(p.name)
    vn = p.with_name(f"rl_model_vecnormalize_{m.group(1)}_steps.pkl") if m else p.with_name(VECNORM_FILE)
    return p, vn


def _check_resume_agent(zip_path: Path, agent: str) -> None:
    for d in (zip_path.parent, zip_path.parent.parent):
        meta, cfg = d / META_FILE, d / "config.yaml"
        found = None
        try:
            if meta.is_file():
                found = json.loads(meta.read_text()).get("agent")
            elif cfg.is_file():
                found = (yaml.safe_load(cfg.read_text()) or {}).get("train_config", {}).get("agent")
        except (OSError, ValueError, AttributeError, yaml.YAMLError):
            logger.warning("could not read %s or %s to check the resumed run's agent", meta, cfg)
        if found is not None:
            if found != agent:
                raise ValueError(f"resume = {zip_path} belongs to a '{found}' run; this run's agent is '{agent}'")
            return


# -- the run --------------------------------------------------------------------------------------


def _run_dir(out, agent: str, seed: int) -> Path:
    base = Path(out) / f"{agent}_s{seed}_{time.strftime('%Y%m%d-%H%M%S')}"
    d, k = base, 1
    while d.exists():
        d, k = base.with_name(f"{base.name}-{k}"), k + 1
    d.mkdir(parents=True)
    return d


def _versions() -> dict:
    import stable_baselines3
    import torch

    return {
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
    }


def set_torch_threads(n: int | None) -> None:
    """``torch.set_num_threads(n)`` (process-wide), unless ``n`` is None."""
    if n is not None:
        import torch

        torch.set_num_threads(int(n))


def _check_prior(config: TrainConfig) -> None:
    if config.agent == "residual" and config.prior not in available_policies():
        raise ValueError(
            f"prior = {config.prior!r} is not a registered policy; allowed: {available_policies()} "
            "(train.py --prior NAME)"
        )


def _prepare_resume(config: TrainConfig, hp: Hyperparams) -> tuple[Path, Path] | None:
    """The (model zip, VecNormalize pickle) to resume from, checked; None for a fresh run."""
    if config.resume is None:
        return None
    resume = resume_files(config.resume)
    _check_resume_agent(resume[0], config.agent)
    if hp.normalize is not None and not resume[1].is_file():
        raise FileNotFoundError(f"{resume[1]} not found; expected the VecNormalize statistics saved with {resume[0]}")
    return resume


def run_record(config: TrainConfig, hp: Hyperparams, resume) -> dict:
    """What ``config.yaml`` holds: the TrainConfig, the YAML entry as used, the resolved settings,
    seeds, the checkpoint resumed from and package versions."""
    cells = scenarios.paper_cells()
    return {
        "train_config": _plain(dataclasses.asdict(config)),
        "hyperparams": _plain(hp.entry),
        "resolved": {
            "env_id": config.env_id,
            "n_envs": hp.n_envs,
            "n_timesteps": hp.n_timesteps,
            "policy": hp.policy,
            "normalize": _plain(hp.normalize),
            "env_kwargs": _plain(hp.env_kwargs),
            "residual_scale": hp.residual_scale,
            "training_options": _plain(hp.options.as_dict()),
            "vec_env": resolve_vec_env(config, hp),
            "train_seeds": [config.seed + i for i in range(hp.n_envs)],
            "eval_seeds": [EVAL_SEED + j for j in range(min(config.eval_episodes, len(cells)))],
            "eval_cells": [list(c) for c in cells],
        },
        "resumed_from": str(resume[0]) if resume else None,
        "versions": _versions(),
    }


def _load_or_build(config: TrainConfig, hp: Hyperparams, env, resume):
    """The model to train: the checkpoint ``resume`` (with its VecNormalize statistics over the
    fresh training envs; returns the env that wraps them) or a fresh one, critic warmed up when
    asked. Returns (model, env)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    if resume is not None:
        if hp.normalize is not None:
            env = VecNormalize.load(str(resume[1]), env.venv)
            env.training, env.norm_reward = True, bool(hp.normalize.get("norm_reward", True))
        model = PPO.load(resume[0], env=env, device=config.device, verbose=config.verbose)
        logger.info("resumed from %s at %d timesteps", resume[0], model.num_timesteps)
        return model, env
    model = build_model(config, hp, env)
    if config.critic_warmup_steps:
        n = math.ceil(config.critic_warmup_steps / hp.n_envs)
        losses = warm_up_critic(model, n, epochs=config.critic_warmup_epochs)
        logger.info("critic warm-up on %d steps: value loss %.4g -> %.4g", n * hp.n_envs, losses[0], losses[-1])
    return model, env


def _make_callbacks(config: TrainConfig, hp: Hyperparams, run_dir: Path, meta: dict):
    """(callbacks, eval env or None): touchdown statistics, checkpoints and the held-out
    evaluation that saves the best agent in ``best/``, as ``config`` turns them on."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    from .callbacks import SaveAgentCallback, ScenarioEvalCallback, TouchdownStatsCallback

    callbacks: list = [TouchdownStatsCallback()]
    if config.checkpoint_freq:
        callbacks.append(
            CheckpointCallback(
                max(config.checkpoint_freq // hp.n_envs, 1),
                str(run_dir / "checkpoints"),
                name_prefix="rl_model",
                save_vecnormalize=hp.normalize is not None,
            )
        )
    eval_env = None
    if config.eval_freq:
        eval_env = make_eval_env(config, hp)
        callbacks.append(
            ScenarioEvalCallback(
                eval_env,
                n_eval_episodes=config.eval_episodes,
                eval_freq=max(config.eval_freq // hp.n_envs, 1),
                log_path=str(run_dir / "eval"),
                best_model_save_path=None,
                deterministic=True,
                callback_on_new_best=SaveAgentCallback(run_dir / "best", meta),
                verbose=config.verbose,
            )
        )
    return callbacks, eval_env


def _learn(config: TrainConfig, hp: Hyperparams, model, callbacks, resumed: bool) -> None:
    from stable_baselines3.common.callbacks import CallbackList

    remaining = hp.n_timesteps - int(model.num_timesteps)
    if remaining <= 0:
        logger.warning("model already has %d >= %d timesteps; nothing to train", model.num_timesteps, hp.n_timesteps)
        return
    model.learn(
        remaining, callback=CallbackList(callbacks), progress_bar=config.progress_bar, reset_num_timesteps=not resumed
    )


def train(config: TrainConfig) -> Path:
    """Train ``config.agent``; returns the run directory (see the module docstring). Every
    setting is checked before the run directory is made."""
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config = {config!r}; allowed: a TrainConfig")
    hp = resolve_hyperparams(config)
    _check_prior(config)
    resume = _prepare_resume(config, hp)
    record = run_record(config, hp, resume)  # also checks that the vector-env kind is available

    set_torch_threads(config.torch_threads)
    run_dir = _run_dir(config.out, config.agent, config.seed)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(_plain(record), sort_keys=False))
    logger.info("run directory %s", run_dir)

    env = make_train_env(config, hp)
    eval_env = run_log = None
    try:
        model, env = _load_or_build(config, hp, env, resume)
        run_log = run_logger(run_dir / "logs", config.tensorboard, config.verbose)
        model.set_logger(run_log)
        meta = agent_meta(config, hp, model)
        callbacks, eval_env = _make_callbacks(config, hp, run_dir, meta)
        _learn(config, hp, model, callbacks, resumed=resume is not None)
        save_agent(run_dir, model, model.get_vec_normalize_env(), dict(meta, num_timesteps=int(model.num_timesteps)))
        logger.info("trained %s to %d timesteps; saved in %s", config.agent, model.num_timesteps, run_dir)
    finally:
        env.close()
        if eval_env is not None:
            eval_env.close()
        if run_log is not None:
            run_log.close()  # progress.csv and the TensorBoard writer
    return run_dir


def evaluate_command(run_dir, config: TrainConfig) -> str:
    """The command that evaluates the agent saved in ``run_dir`` over the paper's grid, in the
    training wind, with the results in ``<run_dir>/evaluation``."""
    d = Path(run_dir)
    return (
        f"python evaluate.py --policies {shlex.quote(str(d))} --grid paper --wind {config.wind} --seeds 3 "
        f"--out {shlex.quote(str(d / 'evaluation'))}"
    )
