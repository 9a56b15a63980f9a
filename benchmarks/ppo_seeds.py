"""PPO from scratch over its training seeds: per-seed held-out figures and rliable's aggregates.

    python -m benchmarks.ppo_seeds [--dir docs/results/ppo_seeds] [--policy-prefix ppo] [--reps 2000]

Reads ``<dir>/seed_<n>/results.csv``, each written by ``evaluate.py`` for one training seed's agent
(the held-out episodes of docs/results/ppo_seeds/README.md: the full 7x7 grid, titan wind,
``--base-seed 1000``, apart from the report's seeds), and prints

* per seed: episodes, median, mean and p95 miss [m], mean touchdown speed [m/s];
* over the seeds, with rliable's aggregates (Agarwal et al. 2021): the IQM, median and mean of the
  per-cell miss (runs = training seeds, tasks = grid cells, each score the mean miss of a seed's
  episodes in the cell) with 95 % stratified-bootstrap confidence intervals, and the IQM of the
  per-seed median and mean miss (runs = seeds, one task) with their intervals. The bootstrap is
  done here as ``rliable.library`` does it: that module needs ``arch``, whose 7.x fails to import
  with pandas 3.

Needs rliable (``pip install -e '.[analysis]'``). With ``--json PATH`` it also writes the figures there.
Lower is better everywhere (misses in m).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

DEFAULT_DIR = Path(__file__).resolve().parents[1] / "docs" / "results" / "ppo_seeds"
_SEED_DIR = re.compile(r"^seed_(\d+)$")


def load_seeds(directory: Path, policy_prefix: str = "ppo") -> dict[int, pd.DataFrame]:
    """{training seed: the rows of its PPO agent} from ``directory/seed_<n>/results.csv``."""
    out = {}
    for d in sorted(directory.iterdir() if directory.is_dir() else ()):
        m = _SEED_DIR.match(d.name)
        if not m or not (d / "results.csv").is_file():
            continue
        df = pd.read_csv(d / "results.csv")
        df = df[df["policy"].astype(str).str.contains(policy_prefix, regex=False)]
        if df.empty:
            raise ValueError(f"{d / 'results.csv'} has no rows of a policy named like {policy_prefix!r}")
        out[int(m.group(1))] = df
    if len(out) < 2:
        raise ValueError(f"{directory}: found {len(out)} seed_<n>/results.csv; allowed: at least 2 training seeds")
    return out


def per_seed(rows: dict[int, pd.DataFrame]) -> dict[int, dict]:
    figures = {}
    for seed, df in rows.items():
        miss = df["miss_distance"].to_numpy(float)
        figures[seed] = {
            "episodes": int(len(df)),
            "touched_down": int(df["touched_down"].sum()),
            "median": float(np.median(miss)),
            "mean": float(miss.mean()),
            "p95": float(np.percentile(miss, 95)),
            "mean_touchdown_speed": float(df["touchdown_speed"].mean()),
        }
    return figures


def cell_matrix(rows: dict[int, pd.DataFrame]) -> np.ndarray:
    """(seeds, cells) mean miss per grid cell; every seed must have flown the same cells."""
    tables = [df.groupby(["r0_scale", "v0_scale"])["miss_distance"].mean() for df in rows.values()]
    index = tables[0].index
    if any(not t.index.equals(index) for t in tables[1:]):
        raise ValueError("the seeds' results.csv hold different grid cells; evaluate every seed on the same grid")
    return np.stack([t.to_numpy(float) for t in tables])


def stratified_bootstrap(scores: np.ndarray, aggregate, reps: int, rng: np.random.Generator) -> tuple[float, list]:
    """(point estimate, 95 % percentile CI) of ``aggregate(scores)`` for a (runs, tasks) matrix, the runs
    resampled with replacement within each task (rliable's StratifiedBootstrap, percentile method)."""
    runs, tasks = scores.shape
    draws = np.empty(reps)
    cols = np.arange(tasks)
    for b in range(reps):
        idx = rng.integers(0, runs, size=(runs, tasks))
        draws[b] = aggregate(scores[idx, cols])
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return float(aggregate(scores)), [float(lo), float(hi)]


def rliable_figures(rows: dict[int, pd.DataFrame], reps: int, seed: int = 0) -> dict:
    """rliable's aggregates (``rliable.metrics``) with stratified-bootstrap CIs. The bootstrap is done
    here: ``rliable.library`` needs the ``arch`` package, whose 7.x release fails to import with pandas 3."""
    from rliable import metrics

    rng = np.random.default_rng(seed)

    def estimate(scores: np.ndarray, funcs: dict) -> dict:
        out = {}
        for name, f in funcs.items():
            point, ci = stratified_bootstrap(scores, f, reps, rng)
            out[name] = {"point": point, "ci95": ci}
        return out

    cells = cell_matrix(rows)
    figs = per_seed(rows)
    seeds_median = np.array([[figs[s]["median"]] for s in rows])
    seeds_mean = np.array([[figs[s]["mean"]] for s in rows])
    per_cell = estimate(
        cells, {"iqm": metrics.aggregate_iqm, "median": metrics.aggregate_median, "mean": metrics.aggregate_mean}
    )
    return {
        "per_cell_miss": per_cell,
        "seed_median_miss": estimate(seeds_median, {"iqm": metrics.aggregate_iqm}),
        "seed_mean_miss": estimate(seeds_mean, {"iqm": metrics.aggregate_iqm}),
        "n_seeds": len(rows),
        "n_cells": int(cells.shape[1]),
        "reps": reps,
    }


def _fmt(e: dict) -> str:
    return f"{e['point']:7.2f}  [{e['ci95'][0]:.2f}, {e['ci95'][1]:.2f}]"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dir", type=Path, default=DEFAULT_DIR, help="directory of seed_<n>/results.csv")
    p.add_argument("--policy-prefix", default="ppo", help="rows whose policy label contains this")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--json", type=Path, default=None, help="also write the figures as JSON here")
    a = p.parse_args(argv)
    try:
        rows = load_seeds(a.dir, a.policy_prefix)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    figs, agg = per_seed(rows), rliable_figures(rows, a.reps)
    print(f"{'seed':>5} {'episodes':>9} {'median [m]':>11} {'mean [m]':>9} {'p95 [m]':>8} {'touchdown [m/s]':>16}")
    for s, f in figs.items():
        print(
            f"{s:>5} {f['episodes']:>9} {f['median']:>11.2f} {f['mean']:>9.2f} {f['p95']:>8.2f} "
            f"{f['mean_touchdown_speed']:>16.2f}"
        )
    print(f"\nrliable over {agg['n_seeds']} training seeds, 95 % stratified-bootstrap CIs ({agg['reps']} reps)")
    print(f"per-cell mean miss [m] ({agg['n_cells']} cells as tasks):")
    for name, e in agg["per_cell_miss"].items():
        print(f"  {name:<7} {_fmt(e)}")
    print(f"IQM of the seeds' median miss [m]: {_fmt(agg['seed_median_miss']['iqm'])}")
    print(f"IQM of the seeds' mean miss [m]:   {_fmt(agg['seed_mean_miss']['iqm'])}")
    order = sorted(figs, key=lambda s: figs[s]["median"])
    print(f"seed with the median held-out median miss: {order[len(order) // 2]}")
    if a.json is not None:
        a.json.write_text(json.dumps({"per_seed": figs, "rliable": agg}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
