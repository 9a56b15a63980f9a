"""Trained agents as policies: saving a trained model and loading it back for evaluation.

A saved agent is a directory with three files (what ``train()`` writes into each run directory
and into ``best/``; ship it by copying the directory to ``models/<agent>/``):

==================== ====================================================================
file                 content
==================== ====================================================================
``model.zip``        the SB3 PPO model (``model.save``)
``vecnormalize.pkl`` the VecNormalize statistics (observation mean/variance, clip)
``agent.json``       what the model needs around it: agent, observation size, normalisation
                     on/off, the training options (``decision_interval``, ``features``,
                     ``shaping_gamma``, ``shaping_weight``; absent in older files: the
                     defaults 1, false, null, 1.0) and, for the residual, residual_scale,
                     prior, prior_kwargs
==================== ====================================================================

``load_policy("ppo", env)`` and ``load_policy("residual", env)`` return :class:`LearnedPolicy`
and :class:`LearnedResidualPolicy`: both take the *raw* env observation and apply the saved
observation normalisation themselves (training off, statistics frozen). A PPO agent trained with
``features`` computes them from the raw observation (``titan_env.wrappers.target_features``) and
one trained with a decision interval k holds each action for k calls of ``predict`` (call
``reset()`` at the start of each episode, or pass ``episode_start``), so it flies a plain
``gym.make("TitanParafoil-v0")`` env. Shaping only changed the training reward.
"""

from __future__ import annotations

import json
import logging
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from titan_env.wrappers import FEATURE_NAMES, TITAN_GRAVITY, target_features
from titan_physics.layout import OBS_BASE_DIM
from titan_physics.validation import check_range

from .registry import load_policy
from .residual import ACTION_DIM, PRIOR_FEATURE_DIM, check_residual_scale, compose_action, query_features, query_prior

logger = logging.getLogger(__name__)

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
MODEL_FILE = "model.zip"
VECNORM_FILE = "vecnormalize.pkl"
META_FILE = "agent.json"
AGENTS = ("ppo", "residual")
OPTION_KEYS = ("decision_interval", "features", "shaping_gamma", "shaping_weight")


@dataclass(frozen=True)
class TrainingOptions:
    """The env's training options an agent was trained with (``titan_env.wrappers``): act every
    ``decision_interval`` control steps, observe ``target_features`` when ``features``, potential-based
    shaping with discount ``shaping_gamma`` (None: off) and ``shaping_weight`` [1/m]."""

    decision_interval: int = 1
    features: bool = False
    shaping_gamma: float | None = None
    shaping_weight: float = 1.0

    def __post_init__(self) -> None:
        k = self.decision_interval
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= 1000:
            raise ValueError(f"decision_interval = {k!r}; allowed: an integer in [1, 1000] (control steps per action)")
        if not isinstance(self.features, bool):
            raise ValueError(f"features = {self.features!r}; allowed: true or false")
        if self.shaping_gamma is not None:
            check_range(self, "shaping_gamma", 0.0, 1.0, lo_open=True)
        check_range(self, "shaping_weight", 0.0, 100.0)

    @classmethod
    def from_meta(cls, meta: dict, where: str = "agent.json") -> TrainingOptions:
        """The options recorded in an ``agent.json`` dict (missing keys: the defaults)."""
        try:
            return cls(**{k: meta[k] for k in OPTION_KEYS if k in meta})
        except (TypeError, ValueError) as e:
            raise ValueError(f"{where}: {e}") from e

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in OPTION_KEYS}

    def env_options(self) -> dict:
        """Keywords of ``make_native_vec_env`` / ``with_training_options`` (shaping only when on)."""
        shaping = self.shaping_gamma is not None and self.shaping_weight > 0
        return dict(
            decision_interval=self.decision_interval,
            features=self.features,
            shaping_gamma=self.shaping_gamma if shaping else None,
            shaping_weight=self.shaping_weight,
        )


def save_agent(directory, model, vec_normalize, meta: dict) -> Path:
    """Write ``model.zip``, ``vecnormalize.pkl`` (when ``vec_normalize`` is not None) and
    ``agent.json`` (``meta``, JSON) into ``directory``; returns it."""
    from .files import atomic_write, write_text

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    # each file atomically (a temporary file, fsync, rename), agent.json last: a kill leaves whole files
    if vec_normalize is not None:
        atomic_write(d / VECNORM_FILE, lambda tmp: vec_normalize.save(str(tmp)))
    atomic_write(d / MODEL_FILE, lambda tmp: model.save(str(tmp)))
    write_text(d / META_FILE, json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return d


def _agent_dir(name: str, path) -> Path:
    """The saved-agent directory of ``path``: the directory itself, or the directory of one of its
    three files (``model.zip``, ``vecnormalize.pkl``, ``agent.json``); default ``models/<name>/``."""
    if path is None:
        return MODELS_DIR / name
    p = Path(path)
    if p.is_dir():
        return p
    if p.name in (MODEL_FILE, VECNORM_FILE, META_FILE) or (p.suffix == ".zip" and not p.exists()):
        return p.parent
    if p.is_file():
        raise ValueError(
            f"path = {str(p)!r} is a file but not one of a saved agent's {MODEL_FILE}, {VECNORM_FILE}, "
            f"{META_FILE}; allowed: a saved '{name}' agent directory or one of those files in it"
        )
    return p


def _require(p: Path, what: str) -> Path:
    from .files import check_regular

    if not (p.exists() or p.is_symlink()):
        raise FileNotFoundError(
            f"{p} not found; expected {what} (a saved agent directory holds {MODEL_FILE}, "
            f"{VECNORM_FILE} and {META_FILE}, as train() writes them)"
        )
    check_regular(p, what)  # a FIFO or a device would hang or never end
    return p


def _read_meta(d: Path, agent: str) -> dict:
    p = _require(d / META_FILE, f"the agent description ({META_FILE}) of a '{agent}' agent")
    try:
        meta = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(
            f"{p} is not a valid agent description (JSON object with 'agent', 'obs_dim', 'normalize'): {e}"
        ) from e
    if not isinstance(meta, dict) or meta.get("agent") not in AGENTS:
        raise ValueError(
            f"{p}: 'agent' = {meta.get('agent') if isinstance(meta, dict) else meta!r}; allowed: one of {AGENTS}"
        )
    if meta["agent"] != agent:
        raise ValueError(f"{p} describes a '{meta['agent']}' agent; expected a '{agent}' agent")
    return meta


def _load_model(p: Path, device: str):
    from stable_baselines3 import PPO

    _require(p, "an SB3 PPO model zip")
    try:
        return PPO.load(p, device=device)
    except Exception as e:  # zipfile, pickle, torch and SB3 errors alike: the file is unusable
        raise ValueError(f"{p} could not be loaded as an SB3 PPO model zip: {type(e).__name__}: {e}") from e


def load_vec_normalize(p: Path):
    """The VecNormalize pickled at ``p``, detached from any env, frozen (training and reward
    normalisation off). Missing or unreadable files raise ``FileNotFoundError``/``ValueError``."""
    from stable_baselines3.common.vec_env import VecNormalize

    _require(p, "a VecNormalize statistics pickle")
    try:
        with open(p, "rb") as f:
            vn = pickle.load(f)
    except Exception as e:  # unpickling garbage raises almost anything
        raise ValueError(f"{p} could not be read as a VecNormalize statistics pickle: {type(e).__name__}: {e}") from e
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"{p} holds a {type(vn).__name__}; expected a pickled VecNormalize")
    vn.training = False
    vn.norm_reward = False
    return vn


def _obs_dim(env) -> int | None:
    space = getattr(env, "single_observation_space", None) or getattr(env, "observation_space", None)
    shape = getattr(space, "shape", None)
    return int(shape[-1]) if shape else None


class LearnedPolicy:
    """A trained SB3 model with its frozen observation normalisation: raw env obs in, action out.

    ``predict(obs, state=None, episode_start=None, deterministic=True)`` on (n,) or (m, n) raw
    observations. With ``options.features`` the model sees ``target_features(obs, gravity)``; with
    ``options.decision_interval`` k > 1 each row's action is computed on calls 0, k, 2k, ... of its
    episode and held in between (``reset()`` or ``episode_start`` starts an episode; a change in the
    batch size starts one for every row).
    """

    def __init__(
        self,
        model,
        vec_normalize=None,
        meta: dict | None = None,
        options: TrainingOptions | None = None,
        gravity: float = TITAN_GRAVITY,
    ) -> None:
        self.model = model
        self.vec_normalize = vec_normalize
        self.meta = dict(meta or {})
        self.options = options if options is not None else TrainingOptions()
        self.gravity = float(gravity)
        self.obs_dim = int(model.observation_space.shape[0])
        if vec_normalize is not None and np.shape(vec_normalize.obs_rms.mean) != (self.obs_dim,):
            raise ValueError(
                f"VecNormalize statistics have shape {np.shape(vec_normalize.obs_rms.mean)}; the model "
                f"expects observations of shape ({self.obs_dim},)"
            )
        self.raw_dim = raw_obs_dim(self.obs_dim, self.options.features)
        self._held: np.ndarray | None = None  # (m, action) actions being held
        self._count: np.ndarray | None = None  # (m,) calls since each row's last decision

    def reset(self) -> None:
        self._held = self._count = None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        return obs if self.vec_normalize is None else self.vec_normalize.normalize_obs(obs)

    def _check(self, obs, n: int) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim not in (1, 2) or obs.shape[-1] != n:
            raise ValueError(f"observation of shape {obs.shape}; allowed: ({n},) or (k, {n})")
        return obs

    def _act(self, raw: np.ndarray, deterministic: bool) -> np.ndarray:
        x = target_features(raw, self.gravity) if self.options.features else raw
        action, _ = self.model.predict(self.normalize(x), deterministic=deterministic)
        return np.asarray(action, dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self._check(observation, self.raw_dim)
        k = self.options.decision_interval
        if k == 1:
            return self._act(obs, deterministic), state
        batch = obs[None] if obs.ndim == 1 else obs
        m = batch.shape[0]
        if self._count is None or self._count.shape[0] != m:
            self._held, self._count = None, np.zeros(m, dtype=np.int64)
        if episode_start is not None:
            self._count[np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (m,))] = 0
        due = self._count % k == 0
        if self._held is None or due.all():
            self._held = self._act(batch, deterministic).reshape(m, -1)
        elif due.any():
            self._held[due] = self._act(batch[due], deterministic).reshape(int(due.sum()), -1)
        self._count += 1
        action = self._held.copy()
        return (action[0] if obs.ndim == 1 else action), state


def raw_obs_dim(model_dim: int, features: bool) -> int:
    """The raw env observation size of a model that sees ``model_dim`` entries (features or raw)."""
    if not features:
        return int(model_dim)
    extra = int(model_dim) - len(FEATURE_NAMES)  # the wind-estimate features, if any
    if extra not in (0, 2):
        raise ValueError(
            f"a features model of observation size {model_dim}; allowed: {len(FEATURE_NAMES)} or "
            f"{len(FEATURE_NAMES) + 2} (with the wind estimate)"
        )
    return OBS_BASE_DIM + extra


class LearnedResidualPolicy(LearnedPolicy):
    """A trained residual composed with its prior: raw env obs in, clipped env action out.

    Per call: query the prior on the raw obs (passing ``episode_start`` on), append its action
    (and its guidance features, when ``agent.json`` records ``prior_features: true``), normalise
    with the saved statistics, predict the residual and return
    ``clip(prior + residual_scale * residual, -1, 1)``. ``reset()`` resets the prior.
    """

    def __init__(self, model, prior, residual_scale: float, vec_normalize=None, meta: dict | None = None) -> None:
        super().__init__(model, vec_normalize, meta)
        if not callable(getattr(prior, "predict", None)):
            raise ValueError(f"prior = {prior!r}; allowed: an object with SB3's predict")
        self.prior = prior
        self.residual_scale = check_residual_scale(residual_scale)
        self.prior_features = self.meta.get("prior_features", False)
        if not isinstance(self.prior_features, bool):
            raise ValueError(f"agent.json: prior_features = {self.prior_features!r}; allowed: true or false")
        if self.prior_features and not callable(getattr(prior, "guidance_features", None)):
            raise ValueError(
                f"the residual observes its prior's guidance features, and prior {type(prior).__name__} has no "
                "guidance_features(); allowed: an SCvx expert"
            )
        self.base_dim = self.obs_dim - ACTION_DIM - (PRIOR_FEATURE_DIM if self.prior_features else 0)
        self._corrections: list[float] = []  # row 0's mean |action - prior action| per step, this episode

    def reset(self) -> None:
        self._corrections = []
        reset = getattr(self.prior, "reset", None)
        if callable(reset):
            reset()

    @property
    def last_episode_stats(self) -> dict:
        """The latest episode's statistics (row 0): how much the residual corrected its prior,
        ``correction_mean`` and ``correction_max`` (the mean over the brakes of |action - prior
        action| per control step, averaged and at its largest, in command units of [-1, 1]), and
        the prior's own (an SCvx expert's plan counts and times), where it keeps them; the
        evaluation records them."""
        stats = getattr(self.prior, "last_episode_stats", None)
        out = dict(stats) if isinstance(stats, dict) else {}
        if self._corrections:
            out.update(correction_mean=float(np.mean(self._corrections)), correction_max=float(max(self._corrections)))
        return out

    def prepare(self) -> None:
        """The prior's ``prepare`` (an SCvx expert builds its formulations), where it has one."""
        prepare = getattr(self.prior, "prepare", None)
        if callable(prepare):
            prepare()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self._check(observation, self.base_dim)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        prior_action = query_prior(self.prior, obs, episode_start).reshape(batch.shape[0], ACTION_DIM)
        parts = [batch, prior_action]
        if self.prior_features:
            parts.append(query_features(self.prior, batch.shape[0]))
        aug = np.concatenate(parts, axis=1)
        residual, _ = self.model.predict(self.normalize(aug), deterministic=deterministic)
        action = compose_action(prior_action, residual, self.residual_scale)
        if episode_start is not None and bool(np.asarray(episode_start, dtype=bool).reshape(-1)[0]):
            self._corrections = []
        self._corrections.append(float(np.mean(np.abs(action[0] - prior_action[0]))))
        return (action[0] if single else action), state


def _load_normalization(d: Path, meta: dict):
    """The frozen VecNormalize of the agent in ``d``, or None when ``agent.json`` says
    ``"normalize": false``. A ``vecnormalize.pkl`` beside ``"normalize": false`` is an error: the
    two disagree on what the model was trained on, and flying it either way could be wrong."""
    normalize = meta.get("normalize", True)
    if not isinstance(normalize, bool):
        raise ValueError(f"{d / META_FILE}: 'normalize' = {normalize!r}; allowed: true or false")
    if normalize:
        return load_vec_normalize(d / VECNORM_FILE)
    if (d / VECNORM_FILE).exists():
        raise ValueError(
            f'{d / META_FILE} says "normalize": false but {d / VECNORM_FILE} is present; the two disagree on '
            f'whether the model saw normalised observations. Set "normalize": true to use the statistics, or '
            f"remove {VECNORM_FILE} if the model was trained without normalisation"
        )
    return None


def _gravity(env) -> float:
    """The env's gravity [m/s^2] (the features' energy uses it), Titan's when the env does not say."""
    config = getattr(getattr(env, "unwrapped", None), "config", None)
    return float(getattr(getattr(config, "atmosphere", None), "gravity", TITAN_GRAVITY))


def _load(agent: str, env, path, device: str):
    d = _agent_dir(agent, path)
    if not d.is_dir():
        raise FileNotFoundError(
            f"{d} not found; expected a saved '{agent}' agent directory with {MODEL_FILE}, "
            f"{VECNORM_FILE} and {META_FILE} (train one with train.py and copy its run directory "
            f"to models/{agent}/, or pass path=)"
        )
    meta = _read_meta(d, agent)
    options = TrainingOptions.from_meta(meta, str(d / META_FILE))
    vn = _load_normalization(d, meta)
    model = _load_model(d / MODEL_FILE, device)
    obs_dim = meta.get("obs_dim")
    if obs_dim is not None and obs_dim != int(model.observation_space.shape[0]):
        raise ValueError(
            f"{d / META_FILE}: 'obs_dim' = {obs_dim!r}, but {d / MODEL_FILE} observes "
            f"{model.observation_space.shape}; the two files are not of one agent"
        )
    n_env = _obs_dim(env) if env is not None else None
    extra = ACTION_DIM + (PRIOR_FEATURE_DIM if meta.get("prior_features") is True else 0)
    n_model = int(model.observation_space.shape[0]) - (extra if agent == "residual" else 0)
    n_model = raw_obs_dim(n_model, options.features)
    if n_env is not None and n_env != n_model:
        raise ValueError(
            f"{d / MODEL_FILE} expects env observations of size {n_model}; the env gives {n_env} "
            "(was it trained with another wind_estimate_noise setting?)"
        )
    logger.info("loaded %s agent from %s", agent, d)
    return d, meta, model, vn, options


def load_ppo(env=None, path=None, device: str = "cpu") -> LearnedPolicy:
    """The PPO agent saved in ``path`` (a directory or one of its files ``model.zip``,
    ``vecnormalize.pkl``, ``agent.json``; default ``models/ppo/``)."""
    _, meta, model, vn, options = _load("ppo", env, path, device)
    return LearnedPolicy(model, vn, meta, options, _gravity(env))


def load_residual(env=None, path=None, prior=None, device: str = "cpu", **prior_kwargs) -> LearnedResidualPolicy:
    """The residual agent saved in ``path`` (as for :func:`load_ppo`; default ``models/residual/``),
    composed with ``prior``.

    ``prior``: a policy object, a registered name, or None for the prior recorded in ``agent.json``
    (normally ``"expert"``, built with the recorded ``prior_kwargs`` so that it plans as it did in
    training; keywords given here replace them).
    """
    d, meta, model, vn, options = _load("residual", env, path, device)
    if options != TrainingOptions():
        raise ValueError(f"{d / META_FILE}: training options {options.as_dict()} on a residual; allowed: the defaults")
    scale = meta.get("residual_scale")
    try:
        scale = check_residual_scale(scale)
    except ValueError as e:
        raise ValueError(f"{d / META_FILE}: {e}") from e
    if prior is None or isinstance(prior, str):
        name = prior or meta.get("prior", "expert")
        kwargs = dict(meta.get("prior_kwargs") or {}) if prior is None else {}
        kwargs.update(prior_kwargs)
        prior = load_policy(name, env, **kwargs)
    elif prior_kwargs:
        raise ValueError(f"prior keywords {sorted(prior_kwargs)} given with a prior object; allowed: only with a name")
    return LearnedResidualPolicy(model, prior, scale, vn, meta)


@dataclass(frozen=True)
class SavedAgent:
    """The settings of a named learned policy ("ppo"): where its saved agent is.

    path: a saved agent directory or one of its files (None: ``models/<agent>/``); device: torch's.
    """

    path: str | os.PathLike | None = None
    device: str = "cpu"


@dataclass(frozen=True)
class SavedResidual(SavedAgent):
    """The settings of the named residual policy ("residual"): where its saved agent is and its prior.

    prior: a registered policy name or a policy object (None: the prior recorded in ``agent.json``);
    prior_options: keyword options of a named prior (replacing the recorded ones).
    """

    prior: object = None
    prior_options: dict = field(default_factory=dict)


def ppo_from_settings(env, settings: SavedAgent) -> LearnedPolicy:
    """``load_ppo`` with :class:`SavedAgent` settings (the builder of the named policy "ppo")."""
    return load_ppo(env, settings.path, settings.device)


def residual_from_settings(env, settings: SavedResidual) -> LearnedResidualPolicy:
    """``load_residual`` with :class:`SavedResidual` settings (the builder of the named policy "residual")."""
    return load_residual(env, settings.path, settings.prior, settings.device, **settings.prior_options)
