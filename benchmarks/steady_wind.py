"""Steady winds from the nominal start: the SCvx expert against the homing law.

Flies both in a uniform steady wind (``ConstantWind``) of each speed towards each direction from the
env's nominal start, and prints each miss with the expert's fallback facts (target reachable?
minimum-landing-error plans, homing-law steps).

    python -m benchmarks.steady_wind [--speeds 1 1.5 2] [--directions 8]
"""

from __future__ import annotations

import argparse
import math
import platform
import time

import gymnasium as gym

import titan_env  # noqa: F401
from agents.expert import SCvxExpert
from agents.homing import HomingPolicy
from titan_env.core.wind import ConstantWind


def fly(env, policy) -> float:
    obs, info = env.reset(seed=0)
    policy.reset()
    while True:
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            return float(info.get("miss_distance", math.nan))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 1.5, 2.0])
    ap.add_argument("--directions", type=int, default=8, help="directions the air moves towards, from North")
    a = ap.parse_args()
    print(f"machine: {platform.platform()} | nominal start, seed 0")
    for speed in a.speeds:
        for i in range(a.directions):
            psi = 2 * math.pi * i / a.directions
            wind = ConstantWind((speed * math.sin(psi), speed * math.cos(psi), 0.0))
            env = gym.make("TitanParafoil-v0", wind=wind)
            expert = SCvxExpert(env)
            t0 = time.perf_counter()
            miss = fly(env, expert)
            wall = time.perf_counter() - t0
            s = expert.last_episode_stats
            print(
                f"{speed:.1f} m/s towards {math.degrees(psi):5.1f} deg: expert {miss:7.2f} m ({wall:.0f} s, "
                f"reachable {s['target_reachable']}, min-error plans {s['min_landing_error_plans']}, homing steps "
                f"{s['fallback_law_steps']}) | homing {fly(env, HomingPolicy(env)):7.2f} m",
                flush=True,
            )


if __name__ == "__main__":
    main()
