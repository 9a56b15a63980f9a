"""Fly one nominal episode and save the trajectory plot: ``python -m titan_env.demo --out DIR``."""

from __future__ import annotations

import argparse
import pathlib

import gymnasium as gym
import numpy as np


def fly(policy_name: str = "unguided", wind: str = "none", seed: int = 0):
    """One episode from the nominal start; returns (frames of the rgb render, final info)."""
    import titan_env  # noqa: F401  (registers the env)
    from agents import load_policy

    env = gym.make("TitanParafoil-v0", wind=wind, render_mode="rgb_array")
    policy = load_policy(policy_name, env.unwrapped)
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    frame = env.render()
    env.close()
    return frame, info


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--policy", default="unguided")
    parser.add_argument("--wind", default="none", choices=["none", "constant", "shear", "titan"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/demo")
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame, info = fly(args.policy, args.wind, args.seed)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plt.imsave(out / "trajectory.png", frame)
    print(
        f"{args.policy}: miss {info.get('miss_distance', float('nan')):.2f} m after {info['time']:.1f} s; "
        f"plot in {out / 'trajectory.png'}"
    )


if __name__ == "__main__":
    main()
