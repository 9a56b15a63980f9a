"""Residual reinforcement learning on top of a prior policy (the SCvx expert by default).

The residual is learned as an ordinary Gymnasium environment, :class:`ResidualWrapper`, so that any
Stable-Baselines3 algorithm can train on it: the agent's action is a *correction* that is added to
the prior's action before it reaches the simulator,

    a_env = clip(a_prior + residual_scale * clip(a_residual, -1, 1), -1, 1),

and the agent observes the simulator's observation followed by the prior's action (and, with
``prior_features``, the prior's guidance state: an SCvx expert's tracking error, time to go, aim
point and wind estimate, ``SCvxExpert.guidance_features``). This module
holds what flies (the wrapper and the action composition); the PPO whose residual starts at zero
and the critic warm-up are training machinery, in :mod:`agents.training.residual_ppo`.

``TitanParafoilResidual-v0`` (registered by :mod:`agents`) builds the wrapper with
:func:`make_residual_env`.
"""

from __future__ import annotations

import logging
import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .registry import load_policy

logger = logging.getLogger(__name__)

RESIDUAL_ENV_ID = "TitanParafoilResidual-v0"
ACTION_DIM = 2
DEFAULT_RESIDUAL_SCALE = 0.5
#: entries of a prior's ``guidance_features()`` row (``agents.expert.policy.GUIDANCE_FEATURES``)
PRIOR_FEATURE_DIM = 12


def check_residual_scale(scale: float) -> float:
    """``scale`` as a float, or a ``ValueError`` unless it lies in (0, 2]."""
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (0.0 < scale <= 2.0):
        raise ValueError(f"residual_scale = {scale!r}; allowed: a number in (0, 2]")
    return float(scale)


def compose_action(prior_action: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The action sent to the simulator: clip(prior + scale * clip(residual, -1, 1), -1, 1).

    Shapes (2,) or (k, 2), broadcast against each other; float32 out.
    """
    r = np.clip(np.asarray(residual, dtype=np.float64), -1.0, 1.0)
    a = np.asarray(prior_action, dtype=np.float64) + scale * r
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def augmented_space(base: spaces.Box, prior_features: bool = False) -> spaces.Box:
    """The residual agent's observation space: ``base`` followed by the prior action in [-1, 1]
    (and the prior's ``PRIOR_FEATURE_DIM`` guidance features, unbounded, with ``prior_features``)."""
    if not isinstance(base, spaces.Box) or len(base.shape) != 1:
        raise ValueError(f"observation space {base!r}; allowed: a 1-D Box")
    n = PRIOR_FEATURE_DIM if prior_features else 0
    low = np.concatenate(
        [base.low.astype(np.float32), -np.ones(ACTION_DIM, np.float32), np.full(n, -np.inf, np.float32)]
    )
    high = np.concatenate(
        [base.high.astype(np.float32), np.ones(ACTION_DIM, np.float32), np.full(n, np.inf, np.float32)]
    )
    return spaces.Box(low, high, dtype=np.float32)


def query_features(prior, k: int | None) -> np.ndarray:
    """The prior's guidance features after its latest ``predict`` (``guidance_features()``), float32,
    shape (PRIOR_FEATURE_DIM,) or (k, PRIOR_FEATURE_DIM). A prior without them, a wrong shape or a
    non-finite entry raises ``ValueError``."""
    get = getattr(prior, "guidance_features", None)
    if not callable(get):
        raise ValueError(
            f"prior {type(prior).__name__} has no guidance_features(); allowed with prior_features: an SCvx expert"
        )
    f = np.asarray(get(), dtype=np.float32)
    want = (PRIOR_FEATURE_DIM,) if k is None else (k, PRIOR_FEATURE_DIM)
    if f.size != int(np.prod(want)):
        raise ValueError(f"prior {type(prior).__name__} returned guidance features of shape {f.shape}; allowed: {want}")
    f = f.reshape(want)
    if not np.all(np.isfinite(f)):
        raise ValueError(f"prior {type(prior).__name__} returned non-finite guidance features {f.tolist()}")
    return f


def query_prior(prior, obs: np.ndarray, episode_start) -> np.ndarray:
    """The prior's deterministic action for ``obs`` ((n,) or (k, n)), clipped to [-1, 1], float32,
    shape (2,) or (k, 2). A wrong shape or a non-finite action raises ``ValueError``."""
    obs = np.asarray(obs)
    k = None if obs.ndim == 1 else obs.shape[0]
    action, _ = prior.predict(obs, state=None, episode_start=episode_start, deterministic=True)
    a = np.asarray(action, dtype=np.float32)
    want = (ACTION_DIM,) if k is None else (k, ACTION_DIM)
    if a.size != int(np.prod(want)):
        raise ValueError(
            f"prior {type(prior).__name__} returned an action of shape {a.shape} for an observation "
            f"of shape {obs.shape}; allowed: {want}"
        )
    a = a.reshape(want)
    if not np.all(np.isfinite(a)):
        raise ValueError(
            f"prior {type(prior).__name__} returned a non-finite action {a.tolist()} for observation {obs.tolist()}"
        )
    return np.clip(a, -1.0, 1.0)


class ResidualWrapper(gym.Wrapper):
    """A TitanParafoil env seen by a residual agent acting on top of ``prior``.

    ``prior`` is any object with SB3's ``predict(obs, state, episode_start, deterministic)`` and,
    optionally, ``reset()`` (the SCvx expert, :class:`agents.UnguidedPolicy`, a test prior...). It
    is queried once per step, deterministically, on the env's observation alone; ``reset()`` is
    called at every env reset and the first query of an episode passes ``episode_start=[True]``,
    later ones ``[False]``.

    ## Action space
    ``Box(-1, 1, (2,), float32)``: the residual ``a_res`` (left, right). The env receives
    ``clip(a_prior + residual_scale * clip(a_res, -1, 1), -1, 1)``; a zero residual reproduces the
    prior exactly.

    ## Observation space
    ``Box(float32)`` of shape (n + 2,), n the env's observation size (15, or 17 with the wind
    estimate):

    ========= ============================================ ====== ========================
    index     meaning                                      unit   bounds
    ========= ============================================ ====== ========================
    0 .. n-1  the env's observation, unchanged              (env)  the env's
    n         prior's left brake command for this step      -      [-1, 1]
    n + 1     prior's right brake command for this step     -      [-1, 1]
    n + 2 ..  with ``prior_features``: the prior's guidance  (see)  unbounded
              features (12, ``GUIDANCE_FEATURES`` of
              ``agents.expert.policy``: tracking error m
              and m/s, time to go s, aim point m, fallback
              flag, wind estimate m/s; NED)
    ========= ============================================ ====== ========================

    The prior action in the observation is the one the residual is added to at the next ``step``.
    At the end of an episode (the observation returned with ``terminated`` or ``truncated``) the
    prior is not queried on the final state; entries n onwards repeat the last prior action (and
    features).

    ## Reward, termination, info
    The env's, unchanged. ``info`` gains ``prior_action``, ``residual`` (clipped) and
    ``applied_action`` (each (2,)).
    """

    def __init__(
        self, env: gym.Env, prior, residual_scale: float = DEFAULT_RESIDUAL_SCALE, prior_features: bool = False
    ) -> None:
        super().__init__(env)
        if not callable(getattr(prior, "predict", None)):
            raise ValueError(
                f"prior = {prior!r}; allowed: an object with SB3's predict(obs, state, episode_start, deterministic)"
            )
        if not isinstance(prior_features, bool):
            raise ValueError(f"prior_features = {prior_features!r}; allowed: true or false")
        if prior_features and not callable(getattr(prior, "guidance_features", None)):
            raise ValueError(
                f"prior_features with prior {type(prior).__name__}, which has no guidance_features(); "
                "allowed: an SCvx expert (or prior_features = false)"
            )
        self.prior = prior
        self.residual_scale = check_residual_scale(residual_scale)
        self.prior_features = prior_features
        self.observation_space = augmented_space(env.observation_space, prior_features)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._prior_action: np.ndarray | None = None
        self._features = np.zeros(0, np.float32)

    @property
    def prior_action(self) -> np.ndarray | None:
        """The prior action the next residual is added to ((2,)), None before the first reset."""
        return None if self._prior_action is None else self._prior_action.copy()

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32), self._prior_action, self._features])

    def _query(self, obs: np.ndarray, start: bool) -> None:
        self._prior_action = query_prior(self.prior, obs, np.array([start]))
        if self.prior_features:
            self._features = query_features(self.prior, None)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        reset = getattr(self.prior, "reset", None)
        if callable(reset):
            reset()
        self._query(obs, True)
        return self._augment(obs), info

    def step(self, action):
        if self._prior_action is None:
            raise RuntimeError("call reset() before step()")
        res = np.asarray(action, dtype=np.float64).reshape(-1)
        if res.shape != (ACTION_DIM,) or not (math.isfinite(res[0]) and math.isfinite(res[1])):
            raise ValueError(f"residual action = {action!r}; allowed: 2 finite values, [left, right] in [-1, 1]")
        res = np.clip(res, -1.0, 1.0).astype(np.float32)
        prior_action = self._prior_action
        applied = compose_action(prior_action, res, self.residual_scale)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        info = dict(info, prior_action=prior_action.copy(), residual=res, applied_action=applied)
        if not (terminated or truncated):
            self._query(obs, False)
        return self._augment(obs), reward, terminated, truncated, info


def make_residual_env(
    prior="expert",
    prior_kwargs: dict | None = None,
    residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    prior_features: bool = False,
    **env_kwargs,
) -> ResidualWrapper:
    """``TitanParafoil-v0`` built with ``env_kwargs`` and wrapped in :class:`ResidualWrapper`.

    ``prior``: a registered policy name (``load_policy(prior, env, **prior_kwargs)``; e.g. the
    expert with a cheaper planning option for training) or a policy object (then ``prior_kwargs``
    must be empty). Entry point of ``TitanParafoilResidual-v0``.
    """
    import titan_env

    env = gym.make(titan_env.ENV_ID, **env_kwargs)
    if isinstance(prior, str):
        prior = load_policy(prior, env, **(prior_kwargs or {}))
    elif prior_kwargs:
        raise ValueError(f"prior_kwargs = {prior_kwargs!r} given with a prior object; allowed: only with a policy name")
    return ResidualWrapper(env, prior, residual_scale, prior_features)
