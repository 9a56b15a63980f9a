"""PPO construction for both agents, and the residual's critic warm-up.

:func:`make_residual_ppo` builds a PPO whose residual starts as exactly zero (zeroed last layer of
the policy mean, small initial exploration), so that training starts from the prior's own
performance; :func:`warm_up_critic` optionally fits the value function to the prior's behaviour
before the policy moves. :func:`build_model` is what ``train()`` calls for a fresh run.

torch and SB3 are imported inside the functions, so that ``import agents`` stays light.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..residual import ACTION_DIM

logger = logging.getLogger(__name__)

DEFAULT_LOG_STD_INIT = -3.0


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


def build_model(config, hp, env):
    """A fresh PPO for ``config.agent`` (a TrainConfig) on ``env`` with the resolved
    hyperparameters ``hp`` (the residual through :func:`make_residual_ppo`), with a silent logger."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    kw = dict(hp.ppo_kwargs, seed=config.seed, device=config.device, verbose=config.verbose)
    model = make_residual_ppo(env, policy=hp.policy, **kw) if config.agent == "residual" else PPO(hp.policy, env, **kw)
    # a silent logger: SB3's default one creates a directory under /tmp on every learn()
    model.set_logger(Logger(folder=None, output_formats=[]))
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


@dataclass(frozen=True)
class PriorRollout:
    """``n_steps`` steps of ``n_envs`` envs with a zero residual: observations (T, n_envs, obs),
    episode starts and rewards (T, n_envs), the observation and dones after the last step, and the
    truncated episodes' terminal observations as (t, env index, observation)."""

    obs: np.ndarray
    starts: np.ndarray
    rewards: np.ndarray
    last_obs: np.ndarray
    last_dones: np.ndarray
    truncations: tuple


def collect_prior_rollout(env, n_steps: int) -> PriorRollout:
    """Reset the VecEnv ``env`` and step it ``n_steps`` times with the residual held at exactly
    zero (so the prior flies), through the public VecEnv API alone."""
    n_envs = env.num_envs
    obs = env.reset()
    zero = np.zeros((n_envs, ACTION_DIM), dtype=np.float32)
    starts = np.ones((n_steps, n_envs), dtype=np.float32)
    rewards = np.zeros((n_steps, n_envs), dtype=np.float32)
    obs_buf = np.zeros((n_steps, n_envs) + obs.shape[1:], dtype=np.float32)
    truncations = []
    start = np.ones(n_envs, dtype=np.float32)
    dones = np.zeros(n_envs, dtype=np.float32)
    for t in range(n_steps):
        obs_buf[t] = obs
        starts[t] = start
        obs, r, d, infos = env.step(zero)
        rewards[t] = r
        for i, info in enumerate(infos):
            if d[i] and info.get("TimeLimit.truncated", False) and info.get("terminal_observation") is not None:
                truncations.append((t, i, np.asarray(info["terminal_observation"], dtype=np.float32)))
        dones = d.astype(np.float32)
        start = dones
    return PriorRollout(obs_buf, starts, rewards, obs, dones, tuple(truncations))


def _fit_critic(model, rollout: PriorRollout, epochs: int, lam: float, batch_size: int, lr: float) -> list[float]:
    """Regress the value net on TD(lambda) returns of ``rollout``, recomputed with the current
    critic before each epoch; truncations bootstrap as SB3 does (reward += gamma V(terminal))."""
    import torch
    import torch.nn.functional as F

    policy, gamma = model.policy, float(model.gamma)
    n_steps, n_envs = rollout.rewards.shape

    def values_of(obs):
        with torch.no_grad():
            t, _ = policy.obs_to_tensor(obs)
            return policy.predict_values(t).cpu().numpy().reshape(-1).astype(np.float32)

    params = critic_parameters(policy)
    opt = torch.optim.Adam(params, lr=lr)
    policy.set_training_mode(True)
    flat_obs = rollout.obs.reshape((n_steps * n_envs,) + rollout.obs.shape[2:])
    rng = np.random.default_rng(0)
    losses = []
    for epoch in range(epochs):
        values = values_of(flat_obs).reshape(n_steps, n_envs)
        r_boot = rollout.rewards.copy()
        for t, i, o in rollout.truncations:
            r_boot[t, i] += gamma * values_of(o[None])[0]
        last_values = values_of(rollout.last_obs)
        targets = _returns(r_boot, rollout.starts, values, last_values, rollout.last_dones, gamma, lam).reshape(-1)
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
    return losses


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
    (:func:`collect_prior_rollout`: its own rollout, through the VecEnv API), then for ``epochs``
    epochs recomputes the TD(lambda) returns with the current critic (lambda = ``gae_lambda``,
    default the model's; 1 gives Monte-Carlo returns bootstrapped only at the rollout's end and at
    truncations) and regresses the value net on them (MSE, Adam, minibatches of ``batch_size``,
    default the model's). Only :func:`critic_parameters` change; the actor, ``log_std`` and
    ``num_timesteps`` do not. With VecNormalize the observation and reward statistics are updated
    by the rollout, as in training. The env is handed back to the model with ``model.set_env``, so
    the next ``learn()`` starts from a fresh reset.

    Returns the mean value loss of each epoch.
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"n_steps = {n_steps!r}; allowed: an integer >= 1")
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"epochs = {epochs!r}; allowed: an integer >= 1")
    env = model.get_env()
    if env is None:
        raise ValueError("model has no environment; allowed: a model built on a VecEnv")
    lam = float(model.gae_lambda if gae_lambda is None else gae_lambda)
    batch_size = int(batch_size or model.batch_size)
    lr = float(model.lr_schedule(1.0) if learning_rate is None else learning_rate)
    rollout = collect_prior_rollout(env, n_steps)
    losses = _fit_critic(model, rollout, epochs, lam, batch_size, lr)
    model.set_env(env)  # public API: drops the model's last observation, learn() resets the env
    return losses
