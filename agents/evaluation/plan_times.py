"""In-flight plan times per policy, from the episodes' ``policy_stats`` (the expert's
``plan_times_s``: the wall time of every plan call of an episode, the first plan, re-plans and
their fallback chains, on the worker that flew it): the report's table of their distribution and
its CDF figure. Policies that plan nothing (homing, PPO from scratch) get no row; the residual reports
its SCvx prior's plans."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .events import episode_stats

#: the plan time a flight computer's re-plan interval leaves at most [s] (the table counts plans over it)
DEADLINE_S = 0.3
FIGURE = "plan_times_cdf.png"


def collect(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """{policy: every plan time [s] of its episodes} for the policies that record plan times."""
    out: dict[str, np.ndarray] = {}
    if "policy_stats" not in df.columns:
        return out
    for policy, sub in df.groupby("policy", sort=False):
        times = [t for cell in sub["policy_stats"] for t in episode_stats(cell).get("plan_times_s", ())]
        values = np.array([t for t in times if isinstance(t, (int, float)) and np.isfinite(t)], dtype=float)
        if values.size:
            out[str(policy)] = values
    return out


def summarize(times: dict[str, np.ndarray]) -> dict[str, dict]:
    """{policy: {"plans", "p50_ms", "p90_ms", "p99_ms", "max_ms", "over_deadline"}}."""
    out = {}
    for policy, t in times.items():
        p50, p90, p99 = np.percentile(t, [50, 90, 99]) * 1e3
        out[policy] = {
            "plans": int(t.size),
            "p50_ms": float(p50),
            "p90_ms": float(p90),
            "p99_ms": float(p99),
            "max_ms": float(t.max() * 1e3),
            "over_deadline": int(np.sum(t > DEADLINE_S)),
        }
    return out


def markdown(summary: dict[str, dict]) -> list[str]:
    """The report's table of plan times (empty when no policy plans)."""
    if not summary:
        return []
    lines = [
        "",
        "## In-flight plan times",
        "",
        "Wall time of every plan call (the first plan, the re-plans and their fallback chains), as the "
        f"workers measured it while flying; the wall time includes the machine's load. `{FIGURE}` shows "
        "their distribution.",
        "",
        f"| policy | plans | p50 [ms] | p90 [ms] | p99 [ms] | max [ms] | over {DEADLINE_S:g} s |",
        "|---|---|---|---|---|---|---|",
    ]
    for policy, s in summary.items():
        lines.append(
            f"| {policy} | {s['plans']} | {s['p50_ms']:.1f} | {s['p90_ms']:.1f} | {s['p99_ms']:.1f} | "
            f"{s['max_ms']:.1f} | {s['over_deadline']} |"
        )
    return lines


def figure(times: dict[str, np.ndarray], path: Path) -> bool:
    """The CDF of the plan times per policy (log time axis); False, and no file, without plan times."""
    if not times:
        return False
    fig, ax = plt.subplots(figsize=(6, 4))
    for policy, t in times.items():
        x = np.sort(t) * 1e3
        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=f"{policy} ({x.size} plans)")
    ax.axvline(DEADLINE_S * 1e3, color="k", ls="--", lw=0.8, label=f"{DEADLINE_S:g} s")
    ax.set_xscale("log")
    ax.set_xlabel("plan wall time [ms]")
    ax.set_ylabel("fraction of plans")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
