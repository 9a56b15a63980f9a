"""How much each residual corrected its prior, from the episodes' ``policy_stats``
(``correction_mean`` and ``correction_max`` of ``LearnedResidualPolicy.last_episode_stats``: the
mean over the brakes of |action - prior action| per control step, in command units of [-1, 1]):
the report's table. Policies that are not residuals get no row."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .events import episode_stats


def summarize(df: pd.DataFrame) -> dict[str, dict]:
    """{policy: {"episodes", "mean", "median", "p95", "max"}}: over its episodes, the per-episode
    mean correction (mean, median, p95) and the largest correction of any step (max)."""
    out: dict[str, dict] = {}
    if "policy_stats" not in df.columns:
        return out
    for policy, sub in df.groupby("policy", sort=False):
        stats = [episode_stats(cell) for cell in sub["policy_stats"]]
        means = [s["correction_mean"] for s in stats if _finite(s.get("correction_mean"))]
        peaks = [s["correction_max"] for s in stats if _finite(s.get("correction_max"))]
        if not means:
            continue
        m = np.asarray(means, dtype=float)
        out[str(policy)] = {
            "episodes": int(m.size),
            "mean": float(m.mean()),
            "median": float(np.median(m)),
            "p95": float(np.percentile(m, 95)),
            "max": float(max(peaks)) if peaks else math.nan,
        }
    return out


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def markdown(summary: dict[str, dict]) -> list[str]:
    """The report's table of the residuals' corrections (empty when no policy is a residual)."""
    if not summary:
        return []
    lines = [
        "",
        "## How much the residuals correct",
        "",
        "Per episode, the mean over its control steps of |action - prior action| (averaged over the two "
        "brakes, command units in [-1, 1]); over the episodes its mean, median and p95, and the largest "
        "correction of any step.",
        "",
        "| policy | episodes | mean | median | p95 | largest step |",
        "|---|---|---|---|---|---|",
    ]
    for policy, s in summary.items():
        lines.append(
            f"| {policy} | {s['episodes']} | {s['mean']:.4f} | {s['median']:.4f} | {s['p95']:.4f} | {s['max']:.4f} |"
        )
    return lines
