"""Trained agents as policies: saving a trained model and loading it back for evaluation.

A saved agent is a directory with three files (what ``train()`` writes into each run directory
and into ``best/``; ship it by copying the directory to ``models/<agent>/``):

==================== ====================================================================
file                 content
==================== ====================================================================
``model.zip``        the SB3 PPO model (``model.save``)
``vecnormalize.pkl`` the VecNormalize statistics (observation mean/variance, clip)
``agent.json``       what the model needs around it: agent, observation size, normalisation
                     on/off and, for the residual, residual_scale, prior, prior_kwargs
==================== ====================================================================

``load_policy("ppo", env)`` and ``load_policy("residual", env)`` return :class:`LearnedPolicy`
and :class:`LearnedResidualPolicy`: both take the *raw* env observation and apply the saved
observation normalisation themselves (training off, statistics frozen).
"""

from __future__ import annotations

import json
import logging
import pickle
from pathlib import Path

import numpy as np

from .registry import load_policy
from .residual import ACTION_DIM, check_residual_scale, compose_action, query_prior

logger = logging.getLogger(__name__)

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
MODEL_FILE = "model.zip"
VECNORM_FILE = "vecnormalize.pkl"
META_FILE = "agent.json"
AGENTS = ("ppo", "residual")


def save_agent(directory, model, vec_normalize, meta: dict) -> Path:
    """Write ``model.zip``, ``vecnormalize.pkl`` (when ``vec_normalize`` is not None) and
    ``agent.json`` (``meta``, JSON) into ``directory``; returns it."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    model.save(d / MODEL_FILE)
    if vec_normalize is not None:
        vec_normalize.save(d / VECNORM_FILE)
    (d / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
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
    if not p.is_file():
        raise FileNotFoundError(
            f"{p} not found; expected {what} (a saved agent directory holds {MODEL_FILE}, "
            f"{VECNORM_FILE} and {META_FILE}, as train() writes them)"
        )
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

    ``predict(obs, state=None, episode_start=None, deterministic=True)`` on (n,) or (k, n).
    """

    def __init__(self, model, vec_normalize=None, meta: dict | None = None) -> None:
        self.model = model
        self.vec_normalize = vec_normalize
        self.meta = dict(meta or {})
        self.obs_dim = int(model.observation_space.shape[0])
        if vec_normalize is not None and np.shape(vec_normalize.obs_rms.mean) != (self.obs_dim,):
            raise ValueError(
                f"VecNormalize statistics have shape {np.shape(vec_normalize.obs_rms.mean)}; the model "
                f"expects observations of shape ({self.obs_dim},)"
            )

    def reset(self) -> None:
        pass

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        return obs if self.vec_normalize is None else self.vec_normalize.normalize_obs(obs)

    def _check(self, obs, n: int) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim not in (1, 2) or obs.shape[-1] != n:
            raise ValueError(f"observation of shape {obs.shape}; allowed: ({n},) or (k, {n})")
        return obs

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self._check(observation, self.obs_dim)
        action, _ = self.model.predict(self.normalize(obs), deterministic=deterministic)
        return np.asarray(action, dtype=np.float32), state


class LearnedResidualPolicy(LearnedPolicy):
    """A trained residual composed with its prior: raw env obs in, clipped env action out.

    Per call: query the prior on the raw obs (passing ``episode_start`` on), append its action,
    normalise with the saved statistics, predict the residual and return
    ``clip(prior + residual_scale * residual, -1, 1)``. ``reset()`` resets the prior.
    """

    def __init__(self, model, prior, residual_scale: float, vec_normalize=None, meta: dict | None = None) -> None:
        super().__init__(model, vec_normalize, meta)
        if not callable(getattr(prior, "predict", None)):
            raise ValueError(f"prior = {prior!r}; allowed: an object with SB3's predict")
        self.prior = prior
        self.residual_scale = check_residual_scale(residual_scale)
        self.base_dim = self.obs_dim - ACTION_DIM

    def reset(self) -> None:
        reset = getattr(self.prior, "reset", None)
        if callable(reset):
            reset()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = self._check(observation, self.base_dim)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        prior_action = query_prior(self.prior, obs, episode_start).reshape(batch.shape[0], ACTION_DIM)
        aug = np.concatenate([batch, prior_action], axis=1)
        residual, _ = self.model.predict(self.normalize(aug), deterministic=deterministic)
        action = compose_action(prior_action, residual, self.residual_scale)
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


def _load(agent: str, env, path, device: str):
    d = _agent_dir(agent, path)
    if not d.is_dir():
        raise FileNotFoundError(
            f"{d} not found; expected a saved '{agent}' agent directory with {MODEL_FILE}, "
            f"{VECNORM_FILE} and {META_FILE} (train one with train.py and copy its run directory "
            f"to models/{agent}/, or pass path=)"
        )
    meta = _read_meta(d, agent)
    vn = _load_normalization(d, meta)
    model = _load_model(d / MODEL_FILE, device)
    n_env = _obs_dim(env) if env is not None else None
    n_model = int(model.observation_space.shape[0]) - (ACTION_DIM if agent == "residual" else 0)
    if n_env is not None and n_env != n_model:
        raise ValueError(
            f"{d / MODEL_FILE} expects env observations of size {n_model}; the env gives {n_env} "
            "(was it trained with another wind_estimate_noise setting?)"
        )
    logger.info("loaded %s agent from %s", agent, d)
    return d, meta, model, vn


def load_ppo(env=None, path=None, device: str = "cpu") -> LearnedPolicy:
    """The PPO agent saved in ``path`` (a directory or one of its files ``model.zip``,
    ``vecnormalize.pkl``, ``agent.json``; default ``models/ppo/``)."""
    _, meta, model, vn = _load("ppo", env, path, device)
    return LearnedPolicy(model, vn, meta)


def load_residual(env=None, path=None, prior=None, device: str = "cpu", **prior_kwargs) -> LearnedResidualPolicy:
    """The residual agent saved in ``path`` (as for :func:`load_ppo`; default ``models/residual/``),
    composed with ``prior``.

    ``prior``: a policy object, a registered name, or None for the prior recorded in ``agent.json``
    (normally ``"expert"``, built with the recorded ``prior_kwargs`` so that it plans as it did in
    training; keywords given here replace them).
    """
    d, meta, model, vn = _load("residual", env, path, device)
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
