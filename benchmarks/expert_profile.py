"""Where the expert's time goes: a profile of a cold plan, a warm re-plan and one expert episode.

    python -m benchmarks.expert_profile [--wind titan] [--seed 0] [--top 0]
    python -m benchmarks.expert_profile --policy expert-identify --truth structural --dispersions titan --episodes 3

Each of the three is run once to compile (numba kernels, the cvxpy/Clarabel builds) and then once
under ``cProfile``; the profile's cumulative times are summed into the stages of a plan
(``STAGES``: discretization, refill of the subproblem's numbers, the solve, solution extraction,
the reachability and fallback checks) and of the flight between plans (the LQR gains, the wind
filter, the env's step). A stage's time includes what it calls; the stages are disjoint by
construction (none calls another), and "other" is the rest of the total. ``--policy``, ``--truth``
and ``--dispersions`` choose the episode's expert and world, and ``--episodes N`` profiles N
episodes (seeds ``seed`` .. ``seed + N - 1`` of the nominal cell) together; the episode lines also
give the CPU time per control step, the floor of a residual's training rate on that prior. The profiler's clock is
the process's CPU time (``time.process_time``), so that other processes on a loaded machine do
not inflate a stage. cProfile's own overhead
weighs on Python-heavy stages more than on compiled ones, so the shares are what to read, not the
absolute times. ``--top N`` also prints the N functions of largest cumulative time.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import platform
import pstats
import time

import numpy as np

#: stage -> the functions (file suffix, function name) whose cumulative time it sums. The plan's
#: stages are the planner's and the SCvx engine's own methods; "solve" is the solver call with
#: whatever wraps it (cvxpy's problem.solve, or the direct Clarabel path), "solver (Clarabel)" the
#: native solve alone.
STAGES: dict[str, tuple[tuple[str, str], ...]] = {
    "discretization (compiled FOH + propagation)": (
        ("guidance/parafoil.py", "discretize"),
        ("guidance/parafoil.py", "propagate_intervals"),
    ),
    "substeps per interval (eigenvalues)": (("guidance/planner.py", "_interval_substeps"),),
    "initial guesses (constant-brake, homing)": (
        ("guidance/parafoil.py", "initial_guess"),
        ("guidance/parafoil.py", "homing_guess"),
        ("guidance/parafoil_guesses.py", "initial_guess"),
        ("guidance/parafoil_guesses.py", "homing_guess"),
    ),
    "reference data (AoA gradient, margins)": (("guidance/parafoil.py", "reference_data"),),
    "subproblem build (first of a formulation)": (
        ("guidance/scvx.py", "_build_parametric"),
        ("guidance/scvx_direct.py", "build"),
    ),
    "refill (scaled model, parameters)": (
        ("guidance/scvx.py", "_scaled_model"),
        ("guidance/scvx.py", "_fill"),
        ("guidance/scvx_direct.py", "refill"),
    ),
    "solve (solver call and its wrapper)": (("guidance/scvx.py", "_run_clarabel"),),
    "solution extraction and merit": (
        ("guidance/scvx.py", "_candidate"),
        ("guidance/scvx.py", "_merit"),
        ("guidance/scvx.py", "_defect_ratio"),
    ),
    "reachability and fallback checks (flown_miss)": (("guidance/planner.py", "flown_miss"),),
    "LQR gains": (("agents/expert/policy.py", "_lqr_gains"),),
    "filter (wind and identified multipliers)": (("agents/expert/estimation.py", "update"),),
    "attitude observer (two-body vehicle)": (("agents/expert/policy.py", "_observe"),),
    "env step": (("titan_env/env.py", "step"),),
}
#: nested lines: the native Clarabel solve and setup inside "solve"
NATIVE = {
    "  of which Clarabel's native solve": ("~", "<method 'solve' of 'builtins.DefaultSolver' objects>"),
}


def _cum(stats: pstats.Stats, path: str, name: str) -> float:
    total = 0.0
    for (file, _, func), (_, _, _, ct, _) in stats.stats.items():
        if func == name and file.replace(os.sep, "/").endswith(path):
            total += ct
    return total


def _native(stats: pstats.Stats, needle: str) -> float:
    return sum(ct for (_, _, func), (_, _, _, ct, _) in stats.stats.items() if func == needle)


def breakdown(label: str, prof: cProfile.Profile, top: int = 0) -> None:
    stats = pstats.Stats(prof)
    total = stats.total_tt
    print(f"\n{label}: {total:.3f} CPU-s under cProfile")
    rows = [(stage, sum(_cum(stats, p, n) for p, n in fns)) for stage, fns in STAGES.items()]
    accounted = 0.0
    for stage, t in rows:
        if t <= 0.0:
            continue
        accounted += t
        print(f"  {stage:48s} {t:8.3f} s {100 * t / total:5.1f} %")
        if stage.startswith("solve"):
            for sub, (_, needle) in NATIVE.items():
                tn = _native(stats, needle)
                print(f"  {sub:48s} {tn:8.3f} s {100 * tn / total:5.1f} %")
    print(f"  {'other':48s} {total - accounted:8.3f} s {100 * (total - accounted) / total:5.1f} %")
    if top:
        stats.sort_stats("cumulative").print_stats(top)


def _profile(fn):
    prof = cProfile.Profile(time.process_time)  # CPU time: a loaded machine's waits are not the code's
    prof.enable()
    out = fn()
    prof.disable()
    return prof, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--wind", default="titan", help="the episode's wind model (default titan)")
    ap.add_argument("--seed", type=int, default=0, help="the seed index of the nominal cell (evaluate.py's)")
    ap.add_argument("--top", type=int, default=0, help="also print the N functions of largest cumulative time")
    ap.add_argument("--policy", default="expert", help="the episode's expert, a registered name (default expert)")
    ap.add_argument("--truth", default="rigid", help="the episode's truth model preset (default rigid)")
    ap.add_argument("--dispersions", default="none", help="the episode's model dispersions (default none)")
    ap.add_argument("--episodes", type=int, default=1, help="episodes profiled together (default 1)")
    a = ap.parse_args()
    import gymnasium as gym

    import titan_env  # noqa: F401
    from agents import load_policy
    from agents.evaluation.config import EvalConfig, make_tasks
    from agents.evaluation.episode import run_episode
    from guidance.parafoil import propagate
    from guidance.planner import ParafoilPlanner, PlanOptions
    from titan_physics.dynamics import Model
    from titan_physics.frames import quat_from_euler
    from titan_physics.layout import STATE_DIM

    print(
        f"machine: {platform.platform()} | {platform.processor() or platform.machine()} | "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}"
    )
    model = Model.build()
    x0 = np.zeros(STATE_DIM)
    x0[0:3], x0[3:6] = [-7.0, 9.0, -183.0], [0.0, 9.0, 8.0]  # the env's nominal start, NED
    x0[6:10] = quat_from_euler(0.0, 0.0, math.pi / 2)
    wind = np.zeros(3)
    planner = ParafoilPlanner(model)

    def cold():
        return planner.plan(x0, wind, options=PlanOptions(first_replan=3.0))

    plan = cold()  # compiles
    T, X = propagate(model, x0, plan, wind)
    x1, e1 = X[30], float(T[30])

    def warm():
        return planner.plan(x1, wind, warm=plan, elapsed=e1, options=PlanOptions(max_iterations=5))

    warm()  # compiles the re-plan's formulation
    prof, p = _profile(cold)
    breakdown(f"cold plan ({len(p.result.iterations)} SCvx iterations, {p.solves} solves)", prof, a.top)
    prof, p = _profile(warm)
    breakdown(f"warm re-plan ({len(p.result.iterations)} SCvx iterations)", prof, a.top)

    env = gym.make("TitanParafoil-v0", wind=a.wind, truth=a.truth, dispersions=a.dispersions)
    policy = load_policy(a.policy, env)
    config = EvalConfig(policies=(a.policy,), grid="paper", wind=a.wind, seeds=a.seed + a.episodes, workers=1)
    tasks = [t for t in make_tasks(config) if (t.r0_scale, t.v0_scale) == (1.0, 1.0) and t.seed >= a.seed]
    run_episode(env, policy, tasks[0])  # compiles the rest (the LQR's fixed-time discretization, ...)
    rows, plans = [], 0

    def episodes():
        nonlocal plans
        for task in tasks:
            rows.append(run_episode(env, policy, task)[0])
            plans += policy.last_episode_stats.get("plans", 0)

    prof, _ = _profile(episodes)
    dt = env.unwrapped._dt  # the control step [s]
    steps = sum(round(float(r["flight_time"]) / dt) for r in rows if math.isfinite(r["flight_time"]))
    misses = ", ".join(f"{r.get('miss_distance', float('nan')):.2f}" for r in rows)
    per_step = f", {1e3 * pstats.Stats(prof).total_tt / steps:.2f} CPU-ms a control step" if steps else ""
    breakdown(
        f"{len(rows)} {a.policy} episode(s) (nominal start, {a.wind} wind, truth {a.truth}, dispersions "
        f"{a.dispersions}, seeds {tasks[0].seed}-{tasks[-1].seed}: {plans} plans, {steps} control steps{per_step}; "
        f"miss {misses} m)",
        prof,
        a.top,
    )


if __name__ == "__main__":
    main()
