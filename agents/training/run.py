"""A training run: ``train(TrainConfig(...)) -> run_dir``, what ``train.py`` calls.

A run directory ``<out>/<agent>_s<seed>_<YYYYmmdd-HHMMSS>/`` holds:

======================== ===================================================================
path                     content
======================== ===================================================================
``config.yaml``          the TrainConfig, the resolved hyperparameters, seeds and versions
``model.zip`` ...        the final agent (``model.zip``, ``vecnormalize.pkl``, ``agent.json``;
                         loadable with ``load_policy(agent, env, path=run_dir)``)
``best/``                the agent with the best evaluation return so far (same three files)
``checkpoints/``         ``rl_model_<N>_steps.zip`` + ``rl_model_vecnormalize_<N>_steps.pkl``,
                         each written atomically (a temporary file, fsync, rename)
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

A run trains to exactly ``timesteps`` (to a multiple of ``n_envs``): learning stops at that step,
not at the end of the rollout. SIGINT and SIGTERM stop it at the next env step: the model, its
normalisation and ``agent.json`` are saved in the run directory at that step and
:class:`TrainingInterrupted` says so (``train.py`` prints the command that resumes); a second signal
stops at once, saving the same way. A resume (``resume``, see :mod:`agents.training.resume`) starts
a new run directory only once the model has loaded, so a failed resume leaves nothing behind; it
refuses settings that would change what the model is, applies the learning settings given to the
loaded model, and records them with the timestep they apply from (``config.yaml``'s ``segments``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import shlex
import shutil
import signal
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

from titan_env import scenarios

from ..files import write_text
from ..learned import save_agent
from ..registry import available_policies
from .config import EVAL_SEED, Hyperparams, TrainConfig, plain_data, resolve_hyperparams
from .envs import make_eval_env, make_train_env, resolve_vec_env
from .residual_ppo import DEFAULT_LOG_STD_INIT, build_model, warm_up_critic
from .resume import RESUMABLE_ENV_KEYS, RESUMABLE_PPO_KEYS, check_fixed, find_resume, fixed_settings, previous_run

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
        "env_kwargs": plain_data(hp.env_kwargs),
        **plain_data(hp.options.as_dict()),
    }
    if config.agent == "residual":
        meta.update(
            residual_scale=hp.residual_scale,
            prior=config.prior,
            prior_kwargs=plain_data(config.prior_kwargs),
            prior_features=config.prior_features,
        )
    return meta


# -- resuming -------------------------------------------------------------------------------------


def resume_files(path, normalize: bool = True) -> tuple[Path, Path]:
    """(model zip, VecNormalize pickle) to resume from ``path`` (:func:`agents.training.resume.find_resume`)."""
    return find_resume(path, normalize)


@dataclasses.dataclass(frozen=True)
class Resume:
    """What a resume continues from: the model zip and its statistics, and the record of the run that
    saved it (``source``: its config.yaml or agent.json; ``kind``: "config" or "agent")."""

    zip: Path
    vecnormalize: Path
    source: Path
    record: dict
    kind: str


def _prepare_resume(config: TrainConfig, hp: Hyperparams) -> Resume | None:
    """The checkpoint to resume from, checked whole and trained with the settings a resume cannot
    change (ValueError naming each that differs); None for a fresh run."""
    if config.resume is None:
        return None
    zip_path, vn = find_resume(config.resume, hp.normalize is not None)
    source, record, kind = previous_run(zip_path)
    current = fixed_settings(yaml.safe_load(yaml.safe_dump(plain_data(base_record(config, hp)))))
    check_fixed(zip_path, source, fixed_settings(record, kind), current)
    return Resume(zip_path, vn, source, record, kind)


class TrainingInterrupted(Exception):
    """Training stopped by SIGINT or SIGTERM before ``timesteps``; the model, its normalisation and
    agent.json are saved in ``run_dir`` at ``num_timesteps``, and ``train(resume=run_dir)`` continues."""

    def __init__(self, run_dir: Path, num_timesteps: int, timesteps: int, signum: int) -> None:
        self.run_dir, self.num_timesteps, self.timesteps, self.signum = Path(run_dir), num_timesteps, timesteps, signum
        name = signal.Signals(signum).name if signum else "an interrupt"
        super().__init__(
            f"{name} at {num_timesteps} of {timesteps} timesteps: the model, its normalisation and agent.json are "
            f"saved in {run_dir}"
        )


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


def base_record(config: TrainConfig, hp: Hyperparams) -> dict:
    """The part of ``config.yaml`` that the settings give: the TrainConfig, the YAML entry as used,
    the resolved settings, seeds and package versions."""
    cells = scenarios.paper_cells()
    return {
        "train_config": plain_data(dataclasses.asdict(config)),
        "hyperparams": plain_data(hp.entry),
        "resolved": {
            "env_id": config.env_id,
            "n_envs": hp.n_envs,
            "n_timesteps": hp.n_timesteps,
            "policy": hp.policy,
            "normalize": plain_data(hp.normalize),
            "env_kwargs": plain_data(hp.env_kwargs),
            "residual_scale": hp.residual_scale,
            "training_options": plain_data(hp.options.as_dict()),
            "vec_env": resolve_vec_env(config, hp),
            "train_seeds": [config.seed + i for i in range(hp.n_envs)],
            "eval_seeds": [EVAL_SEED + j for j in range(min(config.eval_episodes, len(cells)))],
            "eval_cells": [list(c) for c in cells],
        },
        "versions": _versions(),
    }


def _applied(model, hp: Hyperparams) -> dict:
    """The learning settings the model trains with now (as the YAML gives them where it does: a
    schedule such as ``lin_3e-4`` stays a string)."""
    out = {}
    for k in RESUMABLE_PPO_KEYS:
        if k in hp.entry:
            out[k] = hp.entry[k]
        elif hasattr(model, k):
            v = getattr(model, k)
            out[k] = float(v(1.0)) if callable(v) else v
    return plain_data(out)


def run_record(config: TrainConfig, hp: Hyperparams, resume: Resume | None, model=None, run_dir=None) -> dict:
    """What ``config.yaml`` holds: :func:`base_record`, the checkpoint resumed from, and ``segments``:
    the learning settings of each stretch of training, from the timestep it started at (the earlier
    runs' segments first, as their config.yaml recorded them)."""
    record = base_record(config, hp)
    record["resumed_from"] = str(resume.zip) if resume else None
    segments = []
    if resume is not None:
        if resume.kind == "config":
            segments = list(resume.record.get("segments") or [])
            if not segments:  # a run recorded before segments were: its settings as the YAML gave them
                old = resume.record
                segments = [
                    {"from_timestep": None, "hyperparams": old.get("hyperparams"), "resolved": old.get("resolved")}
                ]
        else:
            segments = [{"from_timestep": None, "agent_dir": str(resume.source.parent)}]
    if model is not None:
        segments.append(
            {
                "from_timestep": int(model.num_timesteps),
                "run_dir": str(run_dir) if run_dir is not None else None,
                "ppo": _applied(model, hp),
                "n_envs": hp.n_envs,
                "seed": config.seed,
                "vec_env": resolve_vec_env(config, hp),
                "env": plain_data({k: hp.env_kwargs[k] for k in RESUMABLE_ENV_KEYS if k in hp.env_kwargs}),
            }
        )
    record["segments"] = segments
    return record


def _load_error(zip_path: Path, exc: Exception) -> ValueError:
    text = str(exc)
    if "spaces must have the same shape" in text or "Observation spaces do not match" in text:
        return ValueError(
            f"{zip_path} cannot be resumed on this run's env: {text} (the model's observation size against the "
            "env's; was it trained with other features or wind_estimate_noise?)"
        )
    if "policy kwargs do not equal" in text:
        return ValueError(f"{zip_path} was trained with another network: {text}")
    return ValueError(f"{zip_path} cannot be resumed from: {type(exc).__name__}: {text}")


def _load_or_build(config: TrainConfig, hp: Hyperparams, env, resume: Resume | None):
    """The model to train: the checkpoint ``resume`` (with its VecNormalize statistics over the
    fresh training envs; returns the env that wraps them), the learning settings given applied to
    it, or a fresh one, critic warmed up when asked. Returns (model, env)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    if resume is not None:
        if hp.normalize is not None:
            try:
                env = VecNormalize.load(str(resume.vecnormalize), env.venv)
            except Exception as exc:  # unpickling garbage raises almost anything
                raise _load_error(resume.vecnormalize, exc) from exc
            env.training, env.norm_reward = True, bool(hp.normalize.get("norm_reward", True))
            env.gamma = float(hp.normalize["gamma"])
        applied = {k: hp.ppo_kwargs[k] for k in RESUMABLE_PPO_KEYS if k in hp.ppo_kwargs}
        network = dict(hp.ppo_kwargs.get("policy_kwargs") or {})
        if config.agent == "residual":
            network.setdefault("log_std_init", DEFAULT_LOG_STD_INIT)
        try:
            model = PPO.load(
                resume.zip, env=env, device=config.device, verbose=config.verbose, policy_kwargs=network, **applied
            )
        except Exception as exc:  # zip, pickle, torch and SB3 errors alike: the file cannot be resumed
            raise _load_error(resume.zip, exc) from exc
        logger.info("resumed from %s at %d timesteps (applied: %s)", resume.zip, model.num_timesteps, sorted(applied))
        return model, env
    model = build_model(config, hp, env)
    if config.critic_warmup_steps:
        n = math.ceil(config.critic_warmup_steps / hp.n_envs)
        losses = warm_up_critic(model, n, epochs=config.critic_warmup_epochs)
        logger.info("critic warm-up on %d steps: value loss %.4g -> %.4g", n * hp.n_envs, losses[0], losses[-1])
    return model, env


def _make_callbacks(config: TrainConfig, hp: Hyperparams, run_dir: Path, meta: dict, stop: StopRequest):
    """(callbacks, eval env or None): the stop at ``timesteps`` or on a signal, touchdown statistics,
    atomic checkpoints and the held-out evaluation that saves the best agent in ``best/``, as
    ``config`` turns them on."""
    from .callbacks import (
        AtomicCheckpointCallback,
        SaveAgentCallback,
        ScenarioEvalCallback,
        StopCallback,
        TouchdownStatsCallback,
    )

    callbacks: list = [StopCallback(hp.n_timesteps, stop.event), TouchdownStatsCallback()]
    if config.checkpoint_freq:
        callbacks.append(
            AtomicCheckpointCallback(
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


class StopRequest:
    """How SIGINT and SIGTERM reach a run: before learning, KeyboardInterrupt (nothing to save yet);
    while learning, the first sets ``event`` (learning stops at the next env step, and the run saves),
    a second raises KeyboardInterrupt (stop at once; the run still saves); while saving, none stops
    the save."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.learning = self.saving = False
        self.signum = 0

    def handle(self, signum, frame) -> None:
        if self.saving:  # the model is being written: a signal now would tear nothing, but stop the save
            logger.warning("%s: saving the model; it ends in a moment", signal.Signals(signum).name)
            return
        if self.learning and not self.event.is_set():
            self.signum = signum
            self.event.set()
            logger.warning(
                "%s: saving the model at the next step (send it again to stop at once)", signal.Signals(signum).name
            )
            return
        self.signum = self.signum or signum
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def installed(self):
        """The handler on SIGINT and SIGTERM for the block (main thread only; elsewhere, none)."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {s: signal.signal(s, self.handle) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)


def train(config: TrainConfig) -> Path:
    """Train ``config.agent``; returns the run directory (see the module docstring). Every
    setting is checked, and a checkpoint to resume loaded, before the run directory is made.
    Raises :class:`TrainingInterrupted` (after saving) when SIGINT or SIGTERM stops it early."""
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config = {config!r}; allowed: a TrainConfig")
    hp = resolve_hyperparams(config)
    _check_prior(config)
    resume = _prepare_resume(config, hp)
    resolve_vec_env(config, hp)  # checks that the vector-env kind is available
    stop = StopRequest()
    with stop.installed():
        return _train(config, hp, resume, stop)


def _train(config: TrainConfig, hp: Hyperparams, resume: Resume | None, stop: StopRequest) -> Path:
    set_torch_threads(config.torch_threads)
    env = make_train_env(config, hp)
    eval_env = run_log = run_dir = model = None
    started = False
    try:
        model, env = _load_or_build(config, hp, env, resume)
        run_dir = _run_dir(config.out, config.agent, config.seed)
        record = run_record(config, hp, resume, model, run_dir)
        write_text(run_dir / "config.yaml", yaml.safe_dump(plain_data(record), sort_keys=False))
        logger.info("run directory %s", run_dir)
        run_log = run_logger(run_dir / "logs", config.tensorboard, config.verbose)
        model.set_logger(run_log)
        meta = agent_meta(config, hp, model)
        callbacks, eval_env = _make_callbacks(config, hp, run_dir, meta, stop)
        started = stop.learning = True
        try:
            _learn(config, hp, model, callbacks, resumed=resume is not None)
        except KeyboardInterrupt:  # a second signal: stop at once, and save what there is
            stop.event.set()
        stop.learning, stop.saving = False, True
        save_agent(run_dir, model, model.get_vec_normalize_env(), dict(meta, num_timesteps=int(model.num_timesteps)))
        logger.info("trained %s to %d timesteps; saved in %s", config.agent, model.num_timesteps, run_dir)
    except BaseException:
        if run_dir is not None and not started:  # nothing trained: no directory left behind
            shutil.rmtree(run_dir, ignore_errors=True)
        raise
    finally:
        stop.learning = False  # and signals stay held off (saving) while the envs close
        env.close()
        if eval_env is not None:
            eval_env.close()
        if run_log is not None:
            run_log.close()  # progress.csv and the TensorBoard writer
    if stop.event.is_set() and int(model.num_timesteps) < hp.n_timesteps:
        raise TrainingInterrupted(run_dir, int(model.num_timesteps), hp.n_timesteps, stop.signum)
    return run_dir


def evaluate_command(run_dir, config: TrainConfig) -> str:
    """The command that evaluates the agent saved in ``run_dir`` over the paper's grid, in the
    training wind and the training world (a run under dispersions or a truth model flies the
    dispersion or the mismatch study), with the results in ``<run_dir>/evaluation``."""
    d = Path(run_dir)
    world = (f" --dispersions {config.dispersions}" if config.dispersions != "none" else "") + (
        f" --truth {config.truth}" if config.truth != "rigid" else ""
    )
    return (
        f"python evaluate.py --policies {shlex.quote(str(d))} --grid paper --wind {config.wind}{world} --seeds 3 "
        f"--out {shlex.quote(str(d / 'evaluation'))}"
    )
