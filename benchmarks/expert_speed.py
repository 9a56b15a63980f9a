"""CPU-seconds per episode of the SCvx expert beside the homing law's, and the expert's plan times.

    python -m benchmarks.expert_speed [--wind titan] [--seeds 1] [--reference] [--cells N]

Flies the paper grid (13 cells) x ``--seeds`` seeds of evaluate.py (the same episode seeds) in one
process: the expert (its planner's default, the direct Clarabel interface), the homing law and,
with ``--reference``, the expert on the cvxpy interface (``SCvxSettings.interface="cvxpy"``).
Prints each policy's CPU-seconds per episode (``time.process_time`` around the whole episode:
env steps, filter, LQR and plans; median, mean, max) and, for the experts, the distribution of
the in-flight plan times: every call of ``ParafoilPlanner.plan`` (the first plan, re-plans and
their fallback chains), p50 / p90 / p99 / max of its CPU time and the count over 0.3 s. The miss
distances are printed too, so that a speed-up that changed the landings shows.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time

import numpy as np


class PlanTimer:
    """Records the CPU time [s] of every ``ParafoilPlanner.plan`` call made while it is installed
    (a wrapper around the method, this benchmark's own instrument; the planner is not changed)."""

    def __init__(self) -> None:
        self.times: list[float] = []

    def __enter__(self) -> PlanTimer:
        from guidance.planner import ParafoilPlanner

        self._cls, self._orig = ParafoilPlanner, ParafoilPlanner.plan
        orig, times = self._orig, self.times

        def timed(planner, *args, **kwargs):
            t0 = time.process_time()
            try:
                return orig(planner, *args, **kwargs)
            finally:
                times.append(time.process_time() - t0)

        ParafoilPlanner.plan = timed
        return self

    def __exit__(self, *exc) -> None:
        self._cls.plan = self._orig


def _fly(env, policy, tasks, run_episode) -> tuple[list[float], list[float], list[float]]:
    cpu, misses, plan_times = [], [], []
    prepare = getattr(policy, "prepare", None)
    if callable(prepare):  # every formulation built, as an evaluation worker does
        prepare()
    run_episode(env, policy, tasks[0])  # compiles (numba kernels)
    for task in tasks:
        with PlanTimer() as timer:
            t0 = time.process_time()
            row, _ = run_episode(env, policy, task)
            cpu.append(time.process_time() - t0)
        misses.append(float(row.get("miss_distance", float("nan"))))
        plan_times += timer.times
    return cpu, misses, plan_times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--wind", default="titan")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--cells", type=int, default=13, help="the first N cells of the paper grid (default all 13)")
    ap.add_argument("--reference", action="store_true", help="also fly the expert on the cvxpy interface")
    a = ap.parse_args()
    import gymnasium as gym

    import titan_env  # noqa: F401
    from agents import load_policy
    from agents.evaluation.config import EvalConfig, make_tasks
    from agents.evaluation.episode import run_episode
    from guidance.planner import ParafoilPlanner
    from titan_physics.dynamics import Model

    print(
        f"machine: {platform.platform()} | {platform.processor() or platform.machine()} | "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} | CPU time (process_time)"
    )
    config = EvalConfig(policies=("expert",), grid="paper", wind=a.wind, seeds=a.seeds, workers=1)
    cells = list(dict.fromkeys((t.r0_scale, t.v0_scale) for t in make_tasks(config)))[: a.cells]
    tasks = [t for t in make_tasks(config) if (t.r0_scale, t.v0_scale) in cells]
    env = gym.make("TitanParafoil-v0", wind=a.wind)
    fast_scvx = ParafoilPlanner(Model.build()).scvx
    policies = [("expert", load_policy("expert", env)), ("homing", load_policy("homing", env))]
    if a.reference:
        ref = load_policy("expert", env, scvx=dataclasses.replace(fast_scvx, interface="cvxpy"))
        policies.insert(1, ("expert (cvxpy)", ref))
    print(f"{len(tasks)} episodes: paper grid, {a.seeds} seed(s), {a.wind} wind")
    misses = {}
    for name, policy in policies:
        cpu, miss, plans = _fly(env, policy, [dataclasses.replace(t, policy=name) for t in tasks], run_episode)
        misses[name] = np.array(miss)
        c = np.array(cpu)
        print(
            f"{name:15s} CPU-s/episode median {np.median(c):.3f} mean {c.mean():.3f} max {c.max():.3f}; "
            f"miss median {np.nanmedian(miss):.3f} m",
            flush=True,
        )
        if plans:
            p = np.array(plans)
            print(
                f"{'':15s} plan CPU time over {p.size} plans: p50 {1e3 * np.median(p):.1f} ms, "
                f"p90 {1e3 * np.percentile(p, 90):.1f} ms, p99 {1e3 * np.percentile(p, 99):.1f} ms, "
                f"max {1e3 * p.max():.1f} ms, over 0.3 s: {int(np.sum(p > 0.3))}",
                flush=True,
            )
    if "expert (cvxpy)" in misses:
        d = misses["expert"] - misses["expert (cvxpy)"]
        print(
            f"miss, expert - expert (cvxpy), paired: mean {np.nanmean(d):+.4f} m, max |d| {np.nanmax(np.abs(d)):.4f} m"
        )


if __name__ == "__main__":
    main()
