"""PPO from scratch over its training seeds: each seed's held-out figures and rliable's aggregates.

    python -m benchmarks.ppo_seeds [--dir docs/results/ppo_seeds] [--policy-prefix ppo] [--reps 2000]
    python -m benchmarks.ppo_seeds --dir docs/results/ppo_both_seeds --world both   # a mismatch study per seed

Reads ``<dir>/seed_<n>/results.csv``, each written by ``evaluate.py`` for one training seed's agent on
the same held-out episodes (docs/results/ppo_seeds/README.md: the full 7x7 grid, titan wind,
``--base-seed 1000``, apart from the reports' seeds), and prints

* per seed: episodes, median miss [m] with its 95 % bootstrap CI (the seed's episodes resampled),
  the seed's IQM, mean and p95 miss [m], mean touchdown speed [m/s];
* over the seeds, rliable's aggregates (Agarwal et al. 2021) of the runs x episodes score matrix
  (runs = training seeds, tasks = the held-out episodes, each score one episode's miss [m]): IQM,
  median and mean with 95 % stratified-bootstrap CIs (the runs resampled within each episode). The
  bootstrap is done here as ``rliable.library.StratifiedBootstrap`` does it (percentile interval):
  that module needs ``arch``, whose 7.x fails to import with pandas 3.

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
EPISODE_KEY = ["r0_scale", "v0_scale", "seed"]


def load_seeds(directory: Path, policy_prefix: str = "ppo", world: str | None = None) -> dict[int, pd.DataFrame]:
    """{training seed: the rows of its PPO agent} from ``directory/seed_<n>/results.csv`` (with
    ``world``, a mismatch study's world: ``directory/seed_<n>/<world>/results.csv``)."""
    out = {}
    for d in sorted(directory.iterdir() if directory.is_dir() else ()):
        m = _SEED_DIR.match(d.name)
        if m and world is not None:
            d = d / world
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


def score_matrix(rows: dict[int, pd.DataFrame]) -> np.ndarray:
    """(seeds, episodes) miss [m]: row i is training seed i's agent, column j one held-out episode (the
    same start and wind for every seed). Every seed must have flown the same episodes, once each."""
    tables = []
    for seed, df in rows.items():
        if df.duplicated(EPISODE_KEY).any():
            raise ValueError(f"training seed {seed}: an episode (r0_scale, v0_scale, seed) appears twice")
        tables.append(df.set_index(EPISODE_KEY)["miss_distance"].sort_index())
    index = tables[0].index
    if any(not t.index.equals(index) for t in tables[1:]):
        raise ValueError("the seeds' results.csv hold different episodes; evaluate every seed on the same episodes")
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


def per_seed(rows: dict[int, pd.DataFrame], reps: int, seed: int = 0) -> dict[int, dict]:
    """Each training seed's figures; its median's CI resamples its episodes (percentile bootstrap)."""
    from rliable import metrics

    rng = np.random.default_rng(seed)
    figures = {}
    for s, df in rows.items():
        miss = df["miss_distance"].to_numpy(float)
        _, ci = stratified_bootstrap(miss[:, None], np.median, reps, rng)
        figures[s] = {
            "episodes": int(len(df)),
            "touched_down": int(df["touched_down"].sum()),
            "median": float(np.median(miss)),
            "median_ci95": ci,
            "iqm": float(metrics.aggregate_iqm(miss)),
            "mean": float(miss.mean()),
            "p95": float(np.percentile(miss, 95)),
            "mean_touchdown_speed": float(df["touchdown_speed"].mean()),
        }
    return figures


def rliable_figures(rows: dict[int, pd.DataFrame], reps: int, seed: int = 0) -> dict:
    """rliable's aggregates (``rliable.metrics``) of the (seeds, episodes) score matrix with
    stratified-bootstrap CIs (``stratified_bootstrap``)."""
    from rliable import metrics

    rng = np.random.default_rng(seed)
    scores = score_matrix(rows)
    funcs = {"iqm": metrics.aggregate_iqm, "median": metrics.aggregate_median, "mean": metrics.aggregate_mean}
    out = {}
    for name, f in funcs.items():
        point, ci = stratified_bootstrap(scores, f, reps, rng)
        out[name] = {"point": point, "ci95": ci}
    return {"miss": out, "n_seeds": int(scores.shape[0]), "n_episodes": int(scores.shape[1]), "reps": reps}


def _fmt(point: float, ci: list) -> str:
    return f"{point:7.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dir", type=Path, default=DEFAULT_DIR, help="directory of seed_<n>/results.csv")
    p.add_argument("--policy-prefix", default="ppo", help="rows whose policy label contains this")
    p.add_argument(
        "--world",
        default=None,
        help="a mismatch study's world (exact, parametric, structural, both): read seed_<n>/<world>/results.csv",
    )
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--json", type=Path, default=None, help="also write the figures as JSON here")
    a = p.parse_args(argv)
    if a.reps < 100:
        print(f"error: --reps {a.reps}; allowed: at least 100 bootstrap replications", file=sys.stderr)
        return 2
    try:
        rows = load_seeds(a.dir, a.policy_prefix, a.world)
        agg = rliable_figures(rows, a.reps)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    figs = per_seed(rows, a.reps)
    print(
        f"{'seed':>5} {'episodes':>9} {'median [CI] [m]':>22} {'IQM [m]':>8} {'mean [m]':>9} {'p95 [m]':>8} "
        f"{'touchdown [m/s]':>16}"
    )
    for s, f in figs.items():
        print(
            f"{s:>5} {f['episodes']:>9} {_fmt(f['median'], f['median_ci95']):>22} {f['iqm']:>8.2f} "
            f"{f['mean']:>9.2f} {f['p95']:>8.2f} {f['mean_touchdown_speed']:>16.2f}"
        )
    print(
        f"\nrliable over {agg['n_seeds']} training seeds x {agg['n_episodes']} episodes (score: miss [m]), "
        f"95 % stratified-bootstrap CIs ({agg['reps']} reps):"
    )
    for name, e in agg["miss"].items():
        print(f"  {name:<7} {_fmt(e['point'], e['ci95'])}")
    order = sorted(figs, key=lambda s: figs[s]["median"])
    print(f"seed with the median held-out median miss: {order[len(order) // 2]}")
    if a.json is not None:
        a.json.write_text(json.dumps({"per_seed": figs, "rliable": agg}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
