"""Paired landings of two evaluate.py runs of one policy (e.g. the expert on two versions of the code).

    python -m benchmarks.paired_landings BEFORE_DIR AFTER_DIR [--policy expert] [--after-policy LABEL]

Pairs the episodes of ``results.csv`` in the two run directories by (cell, seed), the episodes
both runs flew, and prints the number of pairs, the paired miss difference (after - before: mean,
its 95 % confidence interval by Student's t, its standard deviation, the largest |difference|), the
largest distance between the two touchdown points and the median ratio of the episodes' wall times
(``wall_time``, as the runs' workers measured them). Episodes that did not touch down in either run
are counted and left out. ``--after-policy``: the label of the policy in AFTER_DIR when it differs (a variant of
``--policy`` flown with ``evaluate.py --variant LABEL=...``).
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import pandas as pd
from scipy import stats

KEY = ["r0_scale", "v0_scale", "seed"]


def paired(before: pd.DataFrame, after: pd.DataFrame) -> dict:
    m = before.merge(after, on=KEY, suffixes=("_before", "_after"))
    down = (m["touched_down_before"] == 1) & (m["touched_down_after"] == 1)
    d = (m["miss_distance_after"] - m["miss_distance_before"])[down].to_numpy()
    wall = (m["wall_time_after"] / m["wall_time_before"])[down].to_numpy() if "wall_time_after" in m else np.array([])
    gap = np.hypot(m["final_e_after"] - m["final_e_before"], m["final_n_after"] - m["final_n_before"])[down]
    n = d.size
    half = float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    return {
        "pairs": n,
        "not_down": int((~down).sum()),
        "mean": float(d.mean()) if n else float("nan"),
        "ci": (float(d.mean()) - half, float(d.mean()) + half) if n else (float("nan"),) * 2,
        "max_abs": float(np.abs(d).max()) if n else float("nan"),
        "sd": float(d.std(ddof=1)) if n > 1 else float("nan"),
        "wall_ratio": float(np.median(wall)) if wall.size else float("nan"),
        "max_touchdown_gap": float(gap.max()) if n else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--policy", default="expert")
    ap.add_argument("--after-policy", default=None, help="the policy's label in AFTER_DIR (default: --policy)")
    a = ap.parse_args()
    runs = []
    for directory, label in ((a.before, a.policy), (a.after, a.after_policy or a.policy)):
        df = pd.read_csv(os.path.join(directory, "results.csv"))
        runs.append(df[df["policy"] == label])
    r = paired(*runs)
    name = a.policy if a.after_policy in (None, a.policy) else f"{a.after_policy} - {a.policy}"
    print(
        f"{name}: {r['pairs']} paired episodes ({r['not_down']} left out, no touchdown in a run); "
        f"miss after - before: mean {r['mean']:+.4f} m, 95 % CI [{r['ci'][0]:+.4f}, {r['ci'][1]:+.4f}] m, "
        f"SD {r['sd']:.2f} m, max |difference| {r['max_abs']:.2e} m; touchdown points at most "
        f"{r['max_touchdown_gap']:.2e} m apart; episode wall time after / before, median over the pairs, "
        f"{r['wall_ratio']:.2f}"
    )


if __name__ == "__main__":
    main()
