"""Planned versus flown: how far a re-plan's own touchdown lies from where its commands land.

Flies the SCvx expert in ``titan`` wind over a few of the paper's cells and, at every plan, flies
that plan's commands open loop on the nonlinear dynamics from the same state with the same wind
estimate (``guidance.parafoil.propagate``). The distance between the plan's last node and that
open-loop touchdown is the plan's dynamic inconsistency: zero for a converged SCvx solution, and
the part of the plan the flight cannot follow otherwise. Compares the re-plan trust regions
(``ExpertSettings.replan_trust_region``) on the same episodes, with the final miss distances.

    python benchmarks/plan_consistency.py [--seeds 3] [--cells 0.8,1.0 1.0,1.0]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from agents.evaluation import episode_seed, make_env
from agents.expert import SCvxExpert
from guidance.parafoil import propagate


def fly(variant: str, cells, seeds: int) -> tuple[list[float], list[float]]:
    env = make_env("titan")
    expert = SCvxExpert(env, replan_trust_region=variant)
    model = env.unwrapped.model
    gaps, misses = [], []
    for r0, v0 in cells:
        for s in range(seeds):
            obs, info = env.reset(
                seed=episode_seed(0, r0, v0, s), options={"r0_scale": r0, "v0_scale": v0, "wind": "titan"}
            )
            expert.reset()
            plans, done = 0, False
            while not done:
                action, _ = expert.predict(obs)
                ep = expert._episodes[0]
                if ep.stats["plans"] != plans and ep.plan is not None:
                    plans = ep.stats["plans"]
                    T, X = propagate(model, ep.x, ep.plan, ep.wind.w)
                    gaps.append(float(np.hypot(*(X[-1, :2] - ep.plan.X[-1, :2]))))
                obs, _, term, trunc, info = env.step(action)
                done = term or trunc
            misses.append(float(info["miss_distance"]))
    return gaps, misses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument(
        "--cells",
        nargs="+",
        default=["0.8,1.0", "1.0,1.0", "1.0,0.8"],
        help="r0_scale,v0_scale pairs (default: 0.8,1.0 1.0,1.0 1.0,0.8)",
    )
    args = ap.parse_args()
    cells = [tuple(float(x) for x in c.split(",")) for c in args.cells]
    print(f"machine: {platform.platform()} | {platform.machine()} | cells {cells} x {args.seeds} seeds, titan wind")
    for variant in ("penalized", "adaptive"):
        t0 = time.perf_counter()
        gaps, misses = fly(variant, cells, args.seeds)
        g, m = np.array(gaps), np.array(misses)
        print(
            f"re-plan trust region {variant:9s}: {len(g)} plans, planned-vs-open-loop touchdown gap "
            f"median {np.median(g):.2f} m, p90 {np.percentile(g, 90):.2f} m, max {g.max():.2f} m | "
            f"miss median {np.median(m):.2f} m, max {m.max():.2f} m | {time.perf_counter() - t0:.0f} s",
            flush=True,
        )


if __name__ == "__main__":
    main()
