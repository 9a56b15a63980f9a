"""Which structural effect costs a policy its accuracy: the policies flown in worlds with one
effect of the ``structural`` truth each, paired against homing and against the exact model.

    python -m benchmarks.truth_effects [--seeds 2] [--policies expert,expert-identify,homing]
                                       [--worlds exact,multibody,...] [--workers 2]

Each world is a ``TruthModel`` with one of the ``structural`` preset's effects at its preset spread
(``titan_physics.truth.STRUCTURAL_SPREADS``): the canopy-payload multibody body alone, its twist
stiffness drawn, the brake time constant drawn, the brake rate limit and dead band, the rigging
asymmetry, the observation latency, and the whole ``structural`` preset. The paper grid x
``--seeds`` seeds of evaluate.py (the same episode seeds), titan wind, no dispersions. Prints per
world and policy the median and mean miss, the paired mean difference against homing in that world
and against the same policy in the exact world, each with a 95 % bootstrap CI, and the episodes in
which the expert's plans failed or its fallback law flew.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from titan_physics.truth import STRUCTURAL_SPREADS, TRUTH_PRESETS, TruthModel, TruthSpreads

S = STRUCTURAL_SPREADS
#: One effect of the ``structural`` preset per world (name -> truth model), the preset itself last.
WORLDS = {
    "exact": TRUTH_PRESETS["rigid"],
    "multibody": TRUTH_PRESETS["multibody"],
    "twist": TruthModel(body="multibody", spreads=TruthSpreads(twist_stiffness=S.twist_stiffness)),
    "brake-lag": TruthModel(spreads=TruthSpreads(brake_time_constant=S.brake_time_constant)),
    "rate-dead-band": TruthModel(spreads=TruthSpreads(rate_limit=S.rate_limit, dead_band=S.dead_band)),
    "asymmetry": TruthModel(spreads=TruthSpreads(asymmetry=S.asymmetry)),
    "latency": TruthModel(spreads=TruthSpreads(latency=S.latency)),
    "structural": TRUTH_PRESETS["structural"],
}


def _fly(job: tuple[str, str, list]) -> list[dict]:
    """One (world, policy) over its tasks, in a worker process: the rows of ``run_episode``."""
    world, policy_name, tasks = job
    from agents.evaluation.episode import EpisodeRunner

    runner = EpisodeRunner()
    truth = "rigid" if WORLDS[world].is_design else WORLDS[world]  # the design model reports no truth
    rows = []
    for task in tasks:
        row, _ = runner.run(dataclasses.replace(task, policy=policy_name, truth=truth))
        stats = json.loads(row["policy_stats"]) if row.get("policy_stats") else {}
        rows.append(
            {
                "world": world,
                "policy": policy_name,
                "cell": (task.r0_scale, task.v0_scale, task.seed),
                "miss": float(row["miss_distance"]) if not row["failed"] else float("nan"),
                "error": row["error"],
                "plan_failures": int(stats.get("plan_failures", 0)),
                "fallback_law": bool(stats.get("fallback_law_used", False)),
            }
        )
    return rows


def _ci(d: np.ndarray) -> str:
    from agents.evaluation.statistics import bootstrap_ci

    d = d[np.isfinite(d)]
    if d.size < 2:
        return "-"
    lo, hi = bootstrap_ci(d, n_samples=2000, seed=0)
    return f"{d.mean():+7.2f} [{lo:+.2f}, {hi:+.2f}]"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--policies", default="expert,expert-identify,homing")
    ap.add_argument("--worlds", default=",".join(WORLDS))
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    worlds = a.worlds.split(",")
    policies = a.policies.split(",")
    bad = [w for w in worlds if w not in WORLDS]
    if bad or "homing" not in policies or a.seeds < 1:
        raise SystemExit(f"worlds {bad} unknown (allowed: {list(WORLDS)}); homing must fly; --seeds >= 1")
    from agents.evaluation.config import EvalConfig, make_tasks

    config = EvalConfig(policies=("homing",), grid="paper", wind="titan", seeds=a.seeds, workers=1)
    tasks = make_tasks(config)
    jobs = [(w, p, tasks) for w in worlds for p in policies]
    print(
        f"machine: {platform.platform()} | {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}\n"
        f"{len(tasks)} episodes per world and policy: paper grid x {a.seeds} seed(s), titan wind; "
        f"{len(jobs)} (world, policy) pairs on {a.workers} worker(s)",
        flush=True,
    )
    t0 = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for done in pool.map(_fly, jobs):
            rows += done
            first = done[0]
            print(f"  {first['world']:15s} {first['policy']:22s} flown ({time.perf_counter() - t0:.0f} s)", flush=True)
    miss = {(r["world"], r["policy"], r["cell"]): r["miss"] for r in rows}
    cells = [(t.r0_scale, t.v0_scale, t.seed) for t in tasks]
    print(
        f"\n{'world':15s} {'policy':22s} {'median':>7s} {'mean':>7s}   {'- homing, paired [95 % CI]':28s} "
        f"{'- exact world, paired':28s} failed plans / fallback law (episodes)"
    )
    for w in worlds:
        for p in policies:
            m = np.array([miss[(w, p, c)] for c in cells])
            vs_homing = m - np.array([miss[(w, "homing", c)] for c in cells])
            vs_exact = m - np.array([miss.get(("exact", p, c), np.nan) for c in cells])
            sub = [r for r in rows if r["world"] == w and r["policy"] == p]
            events = f"{sum(r['plan_failures'] > 0 for r in sub)} / {sum(r['fallback_law'] for r in sub)}"
            homing = _ci(vs_homing) if p != "homing" else "-"
            exact = _ci(vs_exact) if w != "exact" else "-"
            print(f"{w:15s} {p:22s} {np.nanmedian(m):7.2f} {np.nanmean(m):7.2f}   {homing:28s} {exact:28s} {events}")


if __name__ == "__main__":
    main()
