"""Residual reinforcement learning on top of a prior policy (the SCvx expert by default).

The residual is learned as an ordinary Gymnasium environment, :class:`ResidualWrapper`, so that any
Stable-Baselines3 algorithm can train on it: the agent's action is a *correction* that is added to
the prior's action before it reaches the simulator,

    a_env = clip(a_prior + residual_scale * clip(a_residual, -1, 1), -1, 1),

and the agent observes the simulator's observation followed by the prior's action.
:func:`make_residual_ppo` builds a PPO whose residual starts as exactly zero (zeroed last layer of
the policy mean, small initial exploration), so that training starts from the prior's own
performance; :func:`warm_up_critic` optionally fits the value function to the prior's behaviour
before the policy moves.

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
DEFAULT_LOG_STD_INIT = -3.0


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


def augmented_space(base: spaces.Box) -> spaces.Box:
    """The residual agent's observation space: ``base`` followed by the prior action in [-1, 1]."""
    if not isinstance(base, spaces.Box) or len(base.shape) != 1:
        raise ValueError(f"observation space {base!r}; allowed: a 1-D Box")
    low = np.concatenate([base.low.astype(np.float32), -np.ones(ACTION_DIM, np.float32)])
    high = np.concatenate([base.high.astype(np.float32), np.ones(ACTION_DIM, np.float32)])
    return spaces.Box(low, high, dtype=np.float32)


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
    ========= ============================================ ====== ========================

    The prior action in the observation is the one the residual is added to at the next ``step``.
    At the end of an episode (the observation returned with ``terminated`` or ``truncated``) the
    prior is not queried on the final state; entries n, n+1 repeat the last prior action.

    ## Reward, termination, info
    The env's, unchanged. ``info`` gains ``prior_action``, ``residual`` (clipped) and
    ``applied_action`` (each (2,)).
    """

    def __init__(self, env: gym.Env, prior, residual_scale: float = DEFAULT_RESIDUAL_SCALE) -> None:
        super().__init__(env)
        if not callable(getattr(prior, "predict", None)):
            raise ValueError(
                f"prior = {prior!r}; allowed: an object with SB3's predict(obs, state, episode_start, deterministic)"
            )
        self.prior = prior
        self.residual_scale = check_residual_scale(residual_scale)
        self.observation_space = augmented_space(env.observation_space)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._prior_action: np.ndarray | None = None

    @property
    def prior_action(self) -> np.ndarray | None:
        """The prior action the next residual is added to ((2,)), None before the first reset."""
        return None if self._prior_action is None else self._prior_action.copy()

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32), self._prior_action]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        reset = getattr(self.prior, "reset", None)
        if callable(reset):
            reset()
        self._prior_action = query_prior(self.prior, obs, np.array([True]))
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
            self._prior_action = query_prior(self.prior, obs, np.array([False]))
        return self._augment(obs), reward, terminated, truncated, info


def make_residual_env(
    prior="expert", prior_kwargs: dict | None = None, residual_scale: float = DEFAULT_RESIDUAL_SCALE, **env_kwargs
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
    return ResidualWrapper(env, prior, residual_scale)


# -- the PPO residual ------------------------------------------------------------------------------


def zero_action_head(model) -> None:
    """Zero the weights and bias of the last layer of the policy mean (``model.policy.action_net``),
    so that the deterministic action is exactly 0 for every observation."""
    import torch

    head = getattr(model.policy, "action_net", None)
    if not isinstance(head, torch.nn.Linear):
        raise ValueError(
            f"policy.action_net = {head!r}; allowed: a torch.nn.Linear (SB3 Gaussian policy, no gSDE squashing)"
        )
    with torch.no_grad():
        head.weight.zero_()
        head.bias.zero_()


def make_residual_ppo(env, policy="MlpPolicy", policy_kwargs: dict | None = None, **hparams):
    """A PPO on ``env`` (a residual env or VecEnv) whose residual starts as exactly zero.

    ``policy_kwargs`` gets ``log_std_init = -3`` (std ~0.05) unless given; the last layer of the
    policy mean is zeroed after construction (:func:`zero_action_head`). Other keywords go to PPO.
    """
    from stable_baselines3 import PPO

    pk = dict(policy_kwargs or {})
    pk.setdefault("log_std_init", DEFAULT_LOG_STD_INIT)
    if pk.get("squash_output") or hparams.get("use_sde"):
        raise ValueError(
            "use_sde / squash_output are not supported for the residual: a zero mean must map to a zero residual"
        )
    model = PPO(policy, env, policy_kwargs=pk, **hparams)
    zero_action_head(model)
    return model


def critic_parameters(policy) -> list:
    """The parameters of the value function only: the value MLP and head (and the critic's own
    features extractor when it is not shared)."""
    mods = [policy.mlp_extractor.value_net, policy.value_net]
    if not getattr(policy, "share_features_extractor", True):
        mods.append(policy.vf_features_extractor)
    return [p for m in mods for p in m.parameters()]


def _returns(rewards, starts, values, last_values, last_dones, gamma, lam):
    """TD(lambda) returns (GAE + values) over a (T, n_envs) rollout, as SB3 computes them."""
    T = rewards.shape[0]
    adv = np.zeros_like(rewards)
    last = np.zeros(rewards.shape[1], dtype=np.float32)
    for t in reversed(range(T)):
        if t == T - 1:
            nonterminal, next_v = 1.0 - last_dones, last_values
        else:
            nonterminal, next_v = 1.0 - starts[t + 1], values[t + 1]
        delta = rewards[t] + gamma * next_v * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv + values


def warm_up_critic(
    model,
    n_steps: int,
    epochs: int = 10,
    gae_lambda: float | None = None,
    batch_size: int | None = None,
    learning_rate: float | None = None,
) -> list[float]:
    """Fit the value function to the prior's behaviour before the policy moves.

    Collects ``n_steps`` steps per env on ``model.get_env()`` with the residual held at exactly zero
    (so the prior flies), then for ``epochs`` epochs recomputes the TD(lambda) returns with the
    current critic (lambda = ``gae_lambda``, default the model's; 1 gives Monte-Carlo returns
    bootstrapped only at the rollout's end and at truncations) and regresses the value net on them
    (MSE, Adam, minibatches of ``batch_size``, default the model's). Only
    :func:`critic_parameters` change; the actor, ``log_std`` and ``num_timesteps`` do not. With
    VecNormalize the observation and reward statistics are updated by the rollout, as in training.

    Returns the mean value loss of each epoch.
    """
    import torch
    import torch.nn.functional as F

    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"n_steps = {n_steps!r}; allowed: an integer >= 1")
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"epochs = {epochs!r}; allowed: an integer >= 1")
    env = model.get_env()
    if env is None:
        raise ValueError("model has no environment; allowed: a model built on a VecEnv")
    policy = model.policy
    gamma = float(model.gamma)
    lam = float(model.gae_lambda if gae_lambda is None else gae_lambda)
    batch_size = int(batch_size or model.batch_size)
    lr = float(model.lr_schedule(1.0) if learning_rate is None else learning_rate)
    n_envs = env.num_envs

    def values_of(obs):
        with torch.no_grad():
            t, _ = policy.obs_to_tensor(obs)
            return policy.predict_values(t).cpu().numpy().reshape(-1).astype(np.float32)

    obs = env.reset()
    zero = np.zeros((n_envs, ACTION_DIM), dtype=np.float32)
    starts = np.ones((n_steps, n_envs), dtype=np.float32)
    rewards = np.zeros((n_steps, n_envs), dtype=np.float32)
    obs_buf = np.zeros((n_steps, n_envs) + obs.shape[1:], dtype=np.float32)
    # truncation bootstraps as SB3 does: reward += gamma * V(terminal observation)
    trunc_obs: list[tuple[int, int, np.ndarray]] = []
    start = np.ones(n_envs, dtype=np.float32)
    dones = np.zeros(n_envs, dtype=np.float32)
    for t in range(n_steps):
        obs_buf[t] = obs
        starts[t] = start
        obs, r, d, infos = env.step(zero)
        rewards[t] = r
        for i, info in enumerate(infos):
            if d[i] and info.get("TimeLimit.truncated", False) and info.get("terminal_observation") is not None:
                trunc_obs.append((t, i, np.asarray(info["terminal_observation"], dtype=np.float32)))
        dones = d.astype(np.float32)
        start = dones
    last_obs, last_dones = obs, dones

    params = critic_parameters(policy)
    opt = torch.optim.Adam(params, lr=lr)
    policy.set_training_mode(True)
    flat_obs = obs_buf.reshape((n_steps * n_envs,) + obs_buf.shape[2:])
    rng = np.random.default_rng(0)
    losses = []
    for epoch in range(epochs):
        values = values_of(flat_obs).reshape(n_steps, n_envs)
        r_boot = rewards.copy()
        for t, i, o in trunc_obs:
            r_boot[t, i] += gamma * values_of(o[None])[0]
        targets = _returns(r_boot, starts, values, values_of(last_obs), last_dones, gamma, lam).reshape(-1)
        idx = rng.permutation(targets.size)
        epoch_losses = []
        for b in range(0, idx.size, batch_size):
            j = idx[b : b + batch_size]
            o, _ = policy.obs_to_tensor(flat_obs[j])
            v = policy.predict_values(o).flatten()
            loss = F.mse_loss(v, torch.as_tensor(targets[j], device=v.device))
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, model.max_grad_norm)
            opt.step()
            epoch_losses.append(float(loss.item()))
        losses.append(float(np.mean(epoch_losses)))
        logger.info("critic warm-up epoch %d/%d: value loss %.4g", epoch + 1, epochs, losses[-1])
    policy.set_training_mode(False)
    model._last_obs = None  # learn() must start from a fresh reset
    return losses
