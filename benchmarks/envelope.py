"""The wide still-air envelope: starts up to 150 m out, 100-300 m up, any heading, 5-11 m/s.

``envelope_starts(n, seed)`` draws the starts (ENU): horizontal distance uniform in [0, 150] m at
a uniform bearing, altitude uniform in [100, 300] m, heading uniform in [0, 360) deg, horizontal
speed uniform in [5, 11] m/s with the nominal start's sink ratio (8 m/s down per 9 m/s ahead).
``benchmarks/cold_plans.py --envelope N`` plans them cold; this script flies them, the SCvx expert
and the homing law, and prints per start and in total: the miss, whether the expert found the
target reachable, its fallback facts, and the first plan's convergence, iterations and times.

    python -m benchmarks.envelope [--n 50] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import titan_env  # noqa: F401
from agents.expert import SCvxExpert
from agents.homing import HomingPolicy


def envelope_starts(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """n (r0, v0) pairs, ENU [m], [m/s], drawn as the module docstring says."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d, bearing = rng.uniform(0.0, 150.0), rng.uniform(0.0, 2 * math.pi)
        h, heading, speed = rng.uniform(100.0, 300.0), rng.uniform(0.0, 2 * math.pi), rng.uniform(5.0, 11.0)
        r0 = np.array([d * math.sin(bearing), d * math.cos(bearing), h])
        v0 = np.array([speed * math.sin(heading), speed * math.cos(heading), -8.0 / 9.0 * speed])
        out.append((r0, v0))
    return out


def fly(env, policy, r0=None, v0=None, seed: int = 0) -> float:
    """One episode of ``policy`` in ``env`` from (r0, v0) (ENU; None: the env's start); the miss [m]."""
    options = {k: v for k, v in (("r0", r0), ("v0", v0)) if v is not None}
    obs, info = env.reset(seed=seed, options=options or None)
    policy.reset()
    while True:
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            return float(info.get("miss_distance", math.nan))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(f"machine: {platform.platform()} | {a.n} envelope starts, seed {a.seed}, still air", flush=True)
    env = gym.make("TitanParafoil-v0", wind="none")
    expert, homing = SCvxExpert(env), HomingPolicy(env)
    rows = []
    for i, (r0, v0) in enumerate(envelope_starts(a.n, a.seed)):
        t0 = time.perf_counter()
        miss = fly(env, expert, r0, v0)
        wall = time.perf_counter() - t0
        s = expert.last_episode_stats
        first = s.get("first_plan", {})
        hm = fly(env, homing, r0, v0)
        rows.append((miss, hm, s["target_reachable"], first.get("converged", False), s))
        print(
            f"{i:3d} r0 {np.round(r0, 1)} v0 {np.round(v0, 1)}: expert {miss:8.3f} m, homing {hm:8.2f} m | reachable "
            f"{s['target_reachable']}, min-error plans {s['min_landing_error_plans']}, homing steps "
            f"{s['fallback_law_steps']} | first plan converged {first.get('converged')} "
            f"it {first.get('iterations')} {first.get('wall_s', math.nan):.2f} s | {wall:.0f} s",
            flush=True,
        )
    reach = [r for r in rows if r[2]]
    out = [r for r in rows if not r[2]]
    misses = [r[0] for r in reach] or [math.nan]
    print(
        f"reachable {len(reach)}/{len(rows)}: within 1 m {sum(m <= 1.0 for m in misses)}, worst "
        f"{max(misses):.3f} m, median {statistics.median(misses):.4f} m"
    )
    print(
        f"out of reach {len(out)}: expert worse than homing by > 1 m in {sum(r[0] > r[1] + 1.0 for r in out)}; "
        f"first plans converged {sum(r[3] for r in rows)}/{len(rows)}"
    )


if __name__ == "__main__":
    main()
