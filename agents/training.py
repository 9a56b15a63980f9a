"""Training of the learned agents (PPO from scratch and the residual on a prior), as a library.

``train(TrainConfig(...)) -> run_dir`` is what ``train.py`` calls. A run directory
``<out>/<agent>_s<seed>_<YYYYmmdd-HHMMSS>/`` holds:

======================= ===================================================================
path                    content
======================= ===================================================================
``config.yaml``         the TrainConfig, the resolved hyperparameters, seeds and versions
``model.zip`` ...       the final agent (``model.zip``, ``vecnormalize.pkl``, ``agent.json``;
                        loadable with ``load_policy(agent, env, path=run_dir)``)
``best/``               the agent with the best evaluation return so far (same three files)
``checkpoints/``        ``rl_model_<N>_steps.zip`` + ``rl_model_vecnormalize_<N>_steps.pkl``
``eval/evaluations.npz`` EvalCallback's record (timesteps, episode returns and lengths)
``logs/``               ``progress.csv`` and TensorBoard events (SB3's scalars and the
                        touchdown miss distance and speed)
======================= ===================================================================

Training envs: ``TitanParafoil-v0`` with ``start="random"`` and ``wind="titan"`` (defaults),
``n_envs`` of them (SubprocVecEnv, DummyVecEnv for one), seeded ``seed + i``; VecNormalize on
observations and rewards. Evaluation env: the paper's 13 sensitivity cells (``start="nominal"``
with r0_scale/v0_scale per episode, :class:`ScenarioCycle`), episode j of every evaluation seeded
``EVAL_SEED + j`` (disjoint from the training seeds, the same scenarios at every evaluation and
for both agents), rewards unnormalised.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import logging
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from .learned import META_FILE, VECNORM_FILE, save_agent
from .registry import available_policies, load_policy
from .residual import (
    DEFAULT_RESIDUAL_SCALE,
    RESIDUAL_ENV_ID,
    ResidualWrapper,
    check_residual_scale,
    make_residual_ppo,
    warm_up_critic,
)

logger = logging.getLogger(__name__)

AGENTS = ("ppo", "residual")
ENV_IDS = {"ppo": "TitanParafoil-v0", "residual": RESIDUAL_ENV_ID}
HYPERPARAMS_FILE = Path(__file__).resolve().parent.parent / "hyperparams" / "ppo.yml"
WINDS = ("none", "constant", "shear", "titan")
STARTS = ("nominal", "random")
VEC_ENVS = ("auto", "subproc", "dummy")
MAX_SEED = 999_000  # training envs use seed + i (i < n_envs <= MAX_ENVS) < EVAL_SEED
MAX_ENVS = 256
EVAL_SEED = 1_000_000
# keys of an rl-zoo3 entry that are not PPO arguments
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs")


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one training run; validated when built (``ValueError`` naming the field).

    agent: "ppo" (from scratch) or "residual" (on ``prior``).
    timesteps: total env steps of the run (a resumed run trains up to this total); None: the
        YAML's ``n_timesteps``.
    seed: training envs are seeded seed + i; torch and SB3 with ``seed``. In [0, 999000).
    n_envs: parallel training envs; None: the YAML's ``n_envs``.
    wind, start: env options of the training envs (evaluation always uses start="nominal").
    out: parent directory of the run directory.
    prior, prior_kwargs: the residual's prior, ``load_policy(prior, env, **prior_kwargs)``
        (e.g. the expert with a cheaper planning setting).
    residual_scale: in (0, 2]; None: the YAML's ``env_kwargs.residual_scale``, else 0.5.
    hyperparams_file: rl-zoo3-format YAML; hyperparams: overrides of its entry (key -> value).
    env_kwargs: extra TitanParafoil-v0 options, over the YAML's ``env_kwargs``.
    critic_warmup_steps: env steps (all envs together) of zero-residual rollouts to fit the
        critic on before training (residual only; 0: off); critic_warmup_epochs: fitting epochs.
    eval_freq, checkpoint_freq: every so many env steps (all envs together); 0: off.
    eval_episodes: episodes per evaluation (13: each paper cell once).
    resume: a checkpoint zip, a run directory or a saved agent directory to continue from.
    vec_env: "auto" (SubprocVecEnv when n_envs > 1), "subproc" or "dummy".
    torch_threads: ``torch.set_num_threads`` for the learner process (None: torch's default).
        One thread is fastest for these small MLPs, and several threads spinning on a busy
        machine slowed PPO updates down ~6x in our measurements.
    """

    agent: str = "residual"
    timesteps: int | None = None
    seed: int = 0
    n_envs: int | None = None
    wind: str = "titan"
    start: str = "random"
    out: str = "runs"
    prior: str = "expert"
    prior_kwargs: dict = field(default_factory=dict)
    residual_scale: float | None = None
    hyperparams_file: str = str(HYPERPARAMS_FILE)
    hyperparams: dict = field(default_factory=dict)
    env_kwargs: dict = field(default_factory=dict)
    critic_warmup_steps: int = 0
    critic_warmup_epochs: int = 10
    eval_freq: int = 50_000
    eval_episodes: int = 13
    checkpoint_freq: int = 100_000
    resume: str | None = None
    vec_env: str = "auto"
    progress_bar: bool = True
    tensorboard: bool = True
    device: str = "cpu"
    torch_threads: int | None = 1
    verbose: int = 0

    def __post_init__(self) -> None:
        if self.agent not in AGENTS:
            raise ValueError(f"agent = {self.agent!r} is unknown; allowed: {AGENTS}")
        if self.timesteps is not None and (not _is_int(self.timesteps) or self.timesteps < 1):
            raise ValueError(f"timesteps = {self.timesteps!r}; allowed: None or an integer >= 1")
        if not _is_int(self.seed) or not 0 <= self.seed < MAX_SEED:
            raise ValueError(f"seed = {self.seed!r}; allowed: an integer in [0, {MAX_SEED})")
        if self.n_envs is not None and (not _is_int(self.n_envs) or not 1 <= self.n_envs <= MAX_ENVS):
            raise ValueError(f"n_envs = {self.n_envs!r}; allowed: None or an integer in [1, {MAX_ENVS}]")
        if self.wind not in WINDS:
            raise ValueError(f"wind = {self.wind!r} is unknown; allowed: {WINDS}")
        if self.start not in STARTS:
            raise ValueError(f"start = {self.start!r} is unknown; allowed: {STARTS}")
        if not isinstance(self.out, (str, Path)) or not str(self.out):
            raise ValueError(f"out = {self.out!r}; allowed: a directory path")
        if not isinstance(self.prior, str) or not self.prior:
            raise ValueError(f"prior = {self.prior!r}; allowed: a registered policy name, e.g. 'expert', 'unguided'")
        for name in ("prior_kwargs", "hyperparams", "env_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} = {getattr(self, name)!r}; allowed: a dict")
        if self.residual_scale is not None:
            check_residual_scale(self.residual_scale)
        for name in ("critic_warmup_steps", "eval_freq", "checkpoint_freq"):
            v = getattr(self, name)
            if not _is_int(v) or v < 0:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= 0 (0: off)")
        if self.critic_warmup_steps and self.agent != "residual":
            raise ValueError(
                f"critic_warmup_steps = {self.critic_warmup_steps} with agent = {self.agent!r}; "
                "allowed: only for agent 'residual' (0 otherwise)"
            )
        for name in ("critic_warmup_epochs", "eval_episodes"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                raise ValueError(f"{name} = {v!r}; allowed: an integer >= 1")
        if self.torch_threads is not None and (not _is_int(self.torch_threads) or self.torch_threads < 1):
            raise ValueError(f"torch_threads = {self.torch_threads!r}; allowed: None or an integer >= 1")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env = {self.vec_env!r} is unknown; allowed: {VEC_ENVS}")
        if self.resume is not None and not isinstance(self.resume, (str, Path)):
            raise ValueError(f"resume = {self.resume!r}; allowed: None or a path")
        for name in ("progress_bar", "tensorboard"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} = {getattr(self, name)!r}; allowed: True or False")

    @property
    def env_id(self) -> str:
        return ENV_IDS[self.agent]


# -- hyperparameters -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hyperparams:
    """One rl-zoo3 entry, resolved: ``entry`` as read (after overrides) for the record, the rest
    parsed for use."""

    entry: dict
    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict | None  # VecNormalize keywords, None: no normalisation
    env_kwargs: dict
    residual_scale: float | None
    ppo_kwargs: dict  # PPO keywords, policy_kwargs and schedules parsed


def _ppo_arg_names() -> set[str]:
    from stable_baselines3 import PPO

    return set(inspect.signature(PPO.__init__).parameters) - {"self", "policy", "env"}


def _parse_policy_kwargs(value, where: str) -> dict:
    if isinstance(value, dict):
        return dict(value)
    if not isinstance(value, str):
        raise ValueError(f'{where}: policy_kwargs = {value!r}; allowed: a dict or a string like "dict(net_arch=...)"')
    import torch.nn as nn

    try:
        # rl-zoo3 evaluates this string; only dict() and torch.nn are in scope here
        parsed = eval(
            compile(ast.parse(value, mode="eval"), where, "eval"),
            {"__builtins__": {}, "dict": dict, "nn": nn, "list": list},
        )
    except Exception as e:
        raise ValueError(f"{where}: policy_kwargs = {value!r} could not be read: {e}") from e
    if not isinstance(parsed, dict):
        raise ValueError(f"{where}: policy_kwargs = {value!r}; allowed: an expression giving a dict")
    return parsed


def _linear_schedule(initial: float):
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def _parse_schedule(name: str, value, where: str):
    """A number, or rl-zoo3's ``lin_<x>`` (linear decay from x to 0)."""
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            return _linear_schedule(float(value[4:]))
        except ValueError as e:
            raise ValueError(f"{where}: {name} = {value!r}; allowed: a number or 'lin_<number>'") from e
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: {name} = {value!r}; allowed: a number or 'lin_<number>'")
    return float(value)


def _parse_normalize(value, where: str) -> dict | None:
    if isinstance(value, bool):
        return {"norm_obs": True, "norm_reward": True} if value else None
    if isinstance(value, str):
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError) as e:
            raise ValueError(f"{where}: normalize = {value!r}; allowed: true/false or a dict string") from e
    if not isinstance(value, dict):
        raise ValueError(f"{where}: normalize = {value!r}; allowed: true/false or VecNormalize keywords")
    allowed = {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "gamma"}
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ValueError(f"{where}: normalize has unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return dict(value)


def load_hyperparams(path, env_id: str) -> dict:
    """The entry ``env_id`` of the rl-zoo3-format YAML at ``path`` (a dict, as read)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p} not found; expected an rl-zoo3-format hyperparameter YAML")
    try:
        doc = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{p} is not valid YAML: {e}") from e
    if not isinstance(doc, dict) or env_id not in doc or not isinstance(doc[env_id], dict):
        keys = sorted(doc) if isinstance(doc, dict) else []
        raise ValueError(f"{p} has no entry {env_id!r} (a mapping of hyperparameters); entries: {keys}")
    return dict(doc[env_id])


def resolve_hyperparams(config: TrainConfig) -> Hyperparams:
    """The YAML entry of ``config.env_id`` with ``config.hyperparams`` over it, then the fields of
    ``config`` over that: n_envs, timesteps, residual_scale; env options in the order YAML
    ``env_kwargs`` < ``wind``/``start`` < ``config.env_kwargs``."""
    where = f"{config.hyperparams_file} [{config.env_id}]"
    entry = load_hyperparams(config.hyperparams_file, config.env_id)
    entry.update(config.hyperparams)
    allowed = _ppo_arg_names() | set(ZOO_KEYS)
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown hyperparameter(s) {unknown}; allowed: {sorted(allowed)}")
    for k in ("env", "seed", "tensorboard_log", "device", "verbose", "_init_setup_model"):
        if k in entry:
            raise ValueError(f"{where}: {k!r} is set by train(), not by the hyperparameters")
    ppo = {k: v for k, v in entry.items() if k not in ZOO_KEYS}
    if "policy_kwargs" in ppo:
        ppo["policy_kwargs"] = _parse_policy_kwargs(ppo["policy_kwargs"], where)
    for k in ("learning_rate", "clip_range"):
        if k in ppo:
            ppo[k] = _parse_schedule(k, ppo[k], where)
    n_envs = config.n_envs if config.n_envs is not None else entry.get("n_envs", 1)
    if not _is_int(n_envs) or not 1 <= n_envs <= MAX_ENVS:
        raise ValueError(f"{where}: n_envs = {n_envs!r}; allowed: an integer in [1, {MAX_ENVS}]")
    n_timesteps = config.timesteps if config.timesteps is not None else entry.get("n_timesteps")
    if isinstance(n_timesteps, float) and n_timesteps.is_integer():
        n_timesteps = int(n_timesteps)
    if not _is_int(n_timesteps) or n_timesteps < 1:
        raise ValueError(f"{where}: n_timesteps = {n_timesteps!r}; allowed: an integer >= 1 (or pass timesteps)")
    policy = entry.get("policy", "MlpPolicy")
    normalize = _parse_normalize(entry.get("normalize", False), where)
    if normalize is not None:
        normalize.setdefault("gamma", float(ppo.get("gamma", 0.99)))  # rl-zoo3: match the agent's gamma
    if not isinstance(entry.get("env_kwargs") or {}, dict):
        raise ValueError(f"{where}: env_kwargs = {entry['env_kwargs']!r}; allowed: a mapping")
    env_kwargs = dict(entry.get("env_kwargs") or {})
    scale = env_kwargs.pop("residual_scale", None)
    if config.residual_scale is not None:
        scale = config.residual_scale
    if config.agent == "residual":
        scale = check_residual_scale(DEFAULT_RESIDUAL_SCALE if scale is None else scale)
    elif scale is not None:
        raise ValueError(f"{where}: residual_scale is set for agent 'ppo'; allowed: only for 'residual'")
    env_kwargs.update(wind=config.wind, start=config.start)
    env_kwargs.update(config.env_kwargs)  # explicit env options win
    import titan_env

    titan_env.EnvConfig.from_kwargs(None, **env_kwargs)  # validates names and values now, not in a worker
    return Hyperparams(
        entry=entry,
        n_envs=int(n_envs),
        n_timesteps=int(n_timesteps),
        policy=policy,
        normalize=normalize,
        env_kwargs=env_kwargs,
        residual_scale=scale,
        ppo_kwargs=ppo,
    )


# -- environments ----------------------------------------------------------------------------------


class ScenarioCycle(gym.Wrapper):
    """Held-out evaluation scenarios: episode j (counted from the last :meth:`rewind`) starts at
    cell ``cells[j % len(cells)]`` = (r0_scale, v0_scale) with ``start="nominal"`` and the env
    seeded ``seed + j % len(cells)``; ``reset``'s own seed is ignored, its options are kept."""

    def __init__(self, env: gym.Env, cells, seed: int = EVAL_SEED) -> None:
        super().__init__(env)
        self.cells = [(float(r), float(v)) for r, v in cells]
        if not self.cells:
            raise ValueError("cells is empty; allowed: a list of (r0_scale, v0_scale)")
        self.seed = int(seed)
        self._k = 0

    def rewind(self) -> None:
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        j = self._k % len(self.cells)
        self._k += 1
        r, v = self.cells[j]
        opts = dict(options or {}, start="nominal", r0_scale=r, v0_scale=v)
        return self.env.reset(seed=self.seed + j, options=opts)


class EnvFactory:
    """Builds one (picklable, for SubprocVecEnv) env: TitanParafoil-v0 with ``env_kwargs``,
    optionally cycling through evaluation ``cells``, and for the residual wrapped with a fresh
    prior ``load_policy(prior, env, **prior_kwargs)``."""

    def __init__(
        self,
        agent: str,
        env_kwargs: dict,
        prior: str = "expert",
        prior_kwargs: dict | None = None,
        residual_scale: float | None = None,
        cells=None,
    ) -> None:
        self.agent, self.env_kwargs, self.prior = agent, dict(env_kwargs), prior
        self.prior_kwargs, self.residual_scale, self.cells = dict(prior_kwargs or {}), residual_scale, cells

    def __call__(self) -> gym.Env:
        import titan_env

        env = gym.make(titan_env.ENV_ID, **self.env_kwargs)
        if self.cells is not None:
            env = ScenarioCycle(env, self.cells)
        if self.agent == "residual":
            prior = self.prior if not isinstance(self.prior, str) else load_policy(self.prior, env, **self.prior_kwargs)
            env = ResidualWrapper(env, prior, self.residual_scale)
        return env


def _factory(config: TrainConfig, hp: Hyperparams, cells=None) -> EnvFactory:
    return EnvFactory(config.agent, hp.env_kwargs, config.prior, config.prior_kwargs, hp.residual_scale, cells)


def make_train_env(config: TrainConfig, hp: Hyperparams):
    """The training VecEnv (Monitor per env, Subproc/Dummy, VecNormalize when configured)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    kind = config.vec_env if config.vec_env != "auto" else ("subproc" if hp.n_envs > 1 else "dummy")
    venv = make_vec_env(
        _factory(config, hp),
        n_envs=hp.n_envs,
        seed=config.seed,
        vec_env_cls=SubprocVecEnv if kind == "subproc" else DummyVecEnv,
    )
    return VecNormalize(venv, **hp.normalize) if hp.normalize is not None else venv


def make_eval_env(config: TrainConfig, hp: Hyperparams, cells=None):
    """One env cycling through ``cells`` (default the paper's 13), rewards unnormalised."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from titan_env import scenarios

    factory = _factory(config, hp, cells if cells is not None else scenarios.paper_cells())
    venv = DummyVecEnv([lambda: Monitor(factory())])
    if hp.normalize is None:
        return venv
    kw = dict(hp.normalize, norm_reward=False)
    return VecNormalize(venv, training=False, **kw)


def build_model(config: TrainConfig, hp: Hyperparams, env):
    """A fresh PPO for ``config.agent`` on ``env`` (the residual through make_residual_ppo)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    kw = dict(hp.ppo_kwargs, seed=config.seed, device=config.device, verbose=config.verbose)
    model = make_residual_ppo(env, policy=hp.policy, **kw) if config.agent == "residual" else PPO(hp.policy, env, **kw)
    # a silent logger: SB3's default one creates a directory under /tmp on every learn()
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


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


# -- callbacks -------------------------------------------------------------------------------------


def _callbacks():
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class ScenarioEvalCallback(EvalCallback):
        """EvalCallback that rewinds the :class:`ScenarioCycle` before each evaluation, so every
        evaluation flies the same scenarios."""

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.env_method("rewind")
            return super()._on_step()

    class SaveAgentCallback(BaseCallback):
        """Saves the agent (model, VecNormalize, agent.json) into ``directory`` when called (as
        EvalCallback's ``callback_on_new_best``)."""

        def __init__(self, directory: Path, meta: dict) -> None:
            super().__init__()
            self.directory, self.meta = Path(directory), meta

        def _on_step(self) -> bool:
            meta = dict(self.meta, num_timesteps=int(self.model.num_timesteps))
            save_agent(self.directory, self.model, self.model.get_vec_normalize_env(), meta)
            return True

    class TouchdownStatsCallback(BaseCallback):
        """Logs the mean touchdown miss distance [m] and speed [m/s] of the episodes that ended in
        each rollout (``rollout/miss_distance``, ``rollout/touchdown_speed``)."""

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                if "miss_distance" in info:
                    self.logger.record_mean("rollout/miss_distance", float(info["miss_distance"]))
                    self.logger.record_mean("rollout/touchdown_speed", float(info["touchdown_speed"]))
            return True

    return ScenarioEvalCallback, SaveAgentCallback, TouchdownStatsCallback


# -- resuming --------------------------------------------------------------------------------------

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


# -- training --------------------------------------------------------------------------------------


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


def train(config: TrainConfig) -> Path:
    """Train ``config.agent``; returns the run directory (see the module docstring)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize

    import titan_env  # noqa: F401  (registers TitanParafoil-v0)
    from titan_env import scenarios

    if not isinstance(config, TrainConfig):
        raise ValueError(f"config = {config!r}; allowed: a TrainConfig")
    hp = resolve_hyperparams(config)
    if config.agent == "residual" and config.prior not in available_policies():
        raise ValueError(
            f"prior = {config.prior!r} is not a registered policy; allowed: {available_policies()} "
            "(the SCvx expert registers 'expert' once it exists; until then use prior='unguided', "
            "train.py --prior unguided)"
        )
    resume = resume_files(config.resume) if config.resume is not None else None
    if resume is not None:
        _check_resume_agent(resume[0], config.agent)
        if hp.normalize is not None and not resume[1].is_file():
            raise FileNotFoundError(
                f"{resume[1]} not found; expected the VecNormalize statistics saved with {resume[0]}"
            )

    set_torch_threads(config.torch_threads)
    run_dir = _run_dir(config.out, config.agent, config.seed)
    n_cells = len(scenarios.paper_cells())
    record = {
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
            "train_seeds": [config.seed + i for i in range(hp.n_envs)],
            "eval_seeds": [EVAL_SEED + j for j in range(min(config.eval_episodes, n_cells))],
            "eval_cells": [list(c) for c in scenarios.paper_cells()],
        },
        "resumed_from": str(resume[0]) if resume else None,
        "versions": _versions(),
    }
    (run_dir / "config.yaml").write_text(yaml.safe_dump(_plain(record), sort_keys=False))
    logger.info("run directory %s", run_dir)

    env = make_train_env(config, hp)
    eval_env = run_log = None
    try:
        if resume is not None:
            if hp.normalize is not None:
                env = VecNormalize.load(str(resume[1]), env.venv)
                env.training, env.norm_reward = True, bool(hp.normalize.get("norm_reward", True))
            model = PPO.load(resume[0], env=env, device=config.device, verbose=config.verbose)
            logger.info("resumed from %s at %d timesteps", resume[0], model.num_timesteps)
        else:
            model = build_model(config, hp, env)
            if config.critic_warmup_steps:
                n = math.ceil(config.critic_warmup_steps / hp.n_envs)
                losses = warm_up_critic(model, n, epochs=config.critic_warmup_epochs)
                logger.info("critic warm-up on %d steps: value loss %.4g -> %.4g", n * hp.n_envs, losses[0], losses[-1])

        run_log = run_logger(run_dir / "logs", config.tensorboard, config.verbose)
        model.set_logger(run_log)
        meta = agent_meta(config, hp, model)
        ScenarioEvalCallback, SaveAgentCallback, TouchdownStatsCallback = _callbacks()
        callbacks = [TouchdownStatsCallback()]
        if config.checkpoint_freq:
            callbacks.append(
                CheckpointCallback(
                    max(config.checkpoint_freq // hp.n_envs, 1),
                    str(run_dir / "checkpoints"),
                    name_prefix="rl_model",
                    save_vecnormalize=hp.normalize is not None,
                )
            )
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
        remaining = hp.n_timesteps - int(model.num_timesteps)
        if remaining > 0:
            model.learn(
                remaining,
                callback=CallbackList(callbacks),
                progress_bar=config.progress_bar,
                reset_num_timesteps=resume is None,
            )
        else:
            logger.warning(
                "model already has %d >= %d timesteps; nothing to train", model.num_timesteps, hp.n_timesteps
            )
        save_agent(run_dir, model, model.get_vec_normalize_env(), dict(meta, num_timesteps=int(model.num_timesteps)))
        logger.info("trained %s to %d timesteps; saved in %s", config.agent, model.num_timesteps, run_dir)
    finally:
        env.close()
        if eval_env is not None:
            eval_env.close()
        if run_log is not None:
            run_log.close()  # progress.csv and the TensorBoard writer
    return run_dir


def parse_assignments(items, what: str) -> dict[str, Any]:
    """``["k=v", ...]`` -> ``{k: yaml(v)}`` (CLI overrides); a malformed item raises ValueError."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key:
            raise ValueError(f"{what} {item!r}; allowed: key=value")
        try:
            v = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise ValueError(f"{what} {item!r}: the value is not valid YAML: {e}") from e
        if isinstance(v, str):  # YAML 1.1 reads 1e-4 as a string
            try:
                v = float(v)
            except ValueError:
                pass
        out[key] = v
    return out
