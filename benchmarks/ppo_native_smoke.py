"""A short PPO run on the native vector env with the training options: does the miss distance fall?

    python -m benchmarks.ppo_native_smoke [--minutes 2] [--n-envs 16] [--decision-interval 5]
        [--eval-every 20000] [--eval-episodes 16] [--seed 0]

Trains SB3 PPO from scratch on ``make_native_vec_env`` (``start="random"``, Titan wind) with a
decision interval of k control steps, ``VectorTargetFeatures`` and ``VectorPotentialShaping``
(gamma = the agent's, weight 1/m), under ``VecNormalize``, for about ``--minutes`` of wall time.
Before training and every ``--eval-every`` decisions it flies ``--eval-episodes`` held-out episodes
(seeds 10000 + i, the same each time; deterministic policy) and prints the median and max miss
distance [m] (an episode cut by the time limit counts its horizontal distance then) and the mean
env return (the env's own reward, ``info["reward_env"]``, without the shaping). A smoke test of the
machinery, not a tuned result.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.vec_adapter import make_native_vec_env

GAMMA = 0.99


def evaluate(model: PPO, train_env: VecNormalize, options: dict, episodes: int) -> tuple[float, float, float]:
    """(median miss [m], max miss [m], mean env return) over held-out episodes, one per env."""
    env = VecNormalize(make_native_vec_env(episodes, monitor=False, **options), training=False, norm_reward=False)
    env.obs_rms = train_env.obs_rms
    env.seed(10_000)
    obs = env.reset()
    done = np.zeros(episodes, dtype=bool)
    miss, ret = np.zeros(episodes), np.zeros(episodes)
    while not done.all():
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = env.step(action)
        for i, info in enumerate(infos):
            if done[i]:
                continue
            ret[i] += info["reward_env"]
            if dones[i]:
                done[i] = True
                p = info["position_enu"]
                miss[i] = info.get("miss_distance", math.hypot(p[0], p[1]))
    return float(np.median(miss)), float(miss.max()), float(ret.mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--decision-interval", type=int, default=5)
    parser.add_argument("--eval-every", type=int, default=20000, help="decisions (PPO steps) between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    options = {"decision_interval": args.decision_interval, "features": True, "shaping_gamma": GAMMA}
    options["start"] = "random"
    venv = VecNormalize(make_native_vec_env(args.n_envs, **options), gamma=GAMMA, norm_reward=True)
    venv.seed(args.seed)
    model = PPO(
        "MlpPolicy", venv, n_steps=128, batch_size=512, n_epochs=5, gamma=GAMMA, gae_lambda=0.95,
        learning_rate=3e-4, seed=args.seed, device="cpu", verbose=0,
    )  # fmt: skip
    print(f"PPO on the native vector env: {args.n_envs} envs, decision every {args.decision_interval} control steps")
    print(f"{'decisions':>10} {'<= ctrl steps':>14} {'wall [s]':>9} {'median miss [m]':>16} {'max miss [m]':>13} "
          f"{'env return':>11}")  # fmt: skip
    t0 = time.perf_counter()
    trained = 0.0
    while True:
        med, worst, ret = evaluate(model, venv, options, args.eval_episodes)
        steps = model.num_timesteps
        k = args.decision_interval
        print(f"{steps:>10,} {steps * k:>14,} {trained:>9.0f} {med:>16.1f} {worst:>13.1f} {ret:>11.1f}")
        if trained >= 60 * args.minutes:
            break
        t1 = time.perf_counter()
        model.learn(total_timesteps=args.eval_every, reset_num_timesteps=False)
        trained += time.perf_counter() - t1
    print(f"training wall time {trained:.0f} s (evaluations excluded); total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
