"""Steps per second of TitanParafoil-v0 against Pendulum-v1, both through gym.make, in one process.

    python benchmarks/env_speed.py [--steps 20000] [--repeats 7]

Random actions; episodes reset when they end. Each repeat times both envs back to back; the
figure of merit is the median over repeats of the per-repeat ratio (titan / pendulum), which is
robust to the load on a shared machine. Numba compilation happens before timing (warm-up).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import titan_env  # noqa: F401


def steps_per_second(env_id: str, steps: int, seed: int = 0, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    steps_per_second("TitanParafoil-v0", 500)  # warm-up: numba cache load / compile
    steps_per_second("Pendulum-v1", 500)
    titan, pend, ratio = [], [], []
    for _ in range(args.repeats):
        t = steps_per_second("TitanParafoil-v0", args.steps)
        p = steps_per_second("Pendulum-v1", args.steps)
        titan.append(t)
        pend.append(p)
        ratio.append(t / p)
    print(
        f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, python {platform.python_version()}, numpy {np.__version__}"
    )
    print(
        f"TitanParafoil-v0 (wind='titan', 6DoF RK4, dt 0.1 s x 4 substeps): "
        f"median {statistics.median(titan):,.0f} steps/s"
    )
    print(f"Pendulum-v1:                                   median {statistics.median(pend):,.0f} steps/s")
    print(
        f"ratio titan/pendulum: median {statistics.median(ratio):.2f} "
        f"(min {min(ratio):.2f}, max {max(ratio):.2f}) over {args.repeats} repeats of {args.steps} steps"
    )


if __name__ == "__main__":
    main()
