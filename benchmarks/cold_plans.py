"""Cold plans over the full 7 x 7 grid of starts: convergence and iterations, with the first plan
untightened and tightened from its first re-plan on (``ParafoilPlanner.plan(first_replan=...)``).

Each cell's start is the env's nominal start scaled by (r0_scale, v0_scale), planned in still air
(the expert's first plan always starts with a zero wind estimate). Prints, per variant, how many
plans converged within the SCvx cap, the median and largest iteration count and the median wall
time (the first, compiling plan excluded).

    python benchmarks/cold_plans.py [--first-replan 3.0]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from agents.evaluation import make_env
from agents.expert import ExpertSettings
from guidance.planner import ParafoilPlanner, PlanOptions
from titan_env.core.layout import obs_to_state
from titan_env.scenarios import full_grid


def run(first_replan: float | None) -> str:
    env = make_env("none")
    planner = ParafoilPlanner(env.unwrapped.model)
    rows = []
    for r0, v0 in full_grid():
        obs, _ = env.reset(seed=0, options=dict(r0_scale=r0, v0_scale=v0))
        t0 = time.perf_counter()
        plan = planner.plan(obs_to_state(obs), np.zeros(3), options=PlanOptions(first_replan=first_replan))
        rows.append((plan.result.converged, len(plan.result.iterations), time.perf_counter() - t0))
    conv, its, walls = zip(*rows)
    return (
        f"first_replan={first_replan}: {sum(conv)}/{len(rows)} converged, iterations median "
        f"{statistics.median(its):.0f} max {max(its)}, wall median {statistics.median(walls[1:]):.3f} s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--first-replan",
        type=float,
        default=ExpertSettings().replan_interval,
        help="time of the first re-plan [s] for the tightened variant (default: the expert's)",
    )
    a = ap.parse_args()
    print(f"machine: {platform.platform()} | {platform.processor() or platform.machine()}")
    for fr in (None, a.first_replan):
        print(run(fr), flush=True)


if __name__ == "__main__":
    main()
