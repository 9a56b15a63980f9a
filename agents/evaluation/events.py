"""Guidance events per policy, counted from the episodes' ``policy_stats`` (the policy's
``last_episode_stats``): how often the target was out of reach, the planner fell back to the
minimum-landing-error problem, a fallback law flew, or a plan failed. Policies that report none of
these (homing, PPO from scratch) get no row; the residual reports its SCvx prior's."""

from __future__ import annotations

import json

import pandas as pd

#: (summary key, policy_stats key, how an episode counts, the report's column title)
EVENTS = (
    ("target_unreachable", "target_reachable", lambda v: v is False, "a plan found the target out of reach"),
    ("min_landing_error", "fell_back_to_min_landing_error", lambda v: bool(v), "flew a min-landing-error plan"),
    ("fallback_law", "fallback_law_used", lambda v: bool(v), "fallback law flew"),
    ("plan_failures", "plan_failures", lambda v: bool(v) and float(v) > 0, "a plan failed"),
)


def episode_stats(cell) -> dict:
    """One episode's ``policy_stats`` cell as a dict ({} when empty or not a JSON object)."""
    if not isinstance(cell, str) or not cell:
        return {}
    try:
        stats = json.loads(cell)
    except ValueError:
        return {}
    return stats if isinstance(stats, dict) else {}


def count_events(df: pd.DataFrame) -> dict[str, dict[str, int]]:
    """{policy: {"episodes": n, event: episodes with it, ...}} for the policies that report any event key."""
    out: dict[str, dict[str, int]] = {}
    if "policy_stats" not in df.columns:
        return out
    for policy, sub in df.groupby("policy", sort=False):
        stats = [episode_stats(c) for c in sub["policy_stats"]]
        if not any(src in s for s in stats for _, src, _, _ in EVENTS):
            continue
        row = {"episodes": len(stats)}
        for key, src, counts, _ in EVENTS:
            row[key] = int(sum(1 for s in stats if src in s and counts(s[src])))
        out[str(policy)] = row
    return out


def markdown(events: dict[str, dict[str, int]]) -> list[str]:
    """The report's table of guidance events (empty when no policy reports any)."""
    if not events:
        return []
    titles = [title for _, _, _, title in EVENTS]
    lines = [
        "",
        "## Guidance events (episodes)",
        "",
        "Episodes in which a plan found the target out of reach (its own start or a later gust; the "
        "re-plans may still land on it), the planner flew a minimum-landing-error plan, the fallback "
        "law flew, or a plan failed (the expert's `last_episode_stats`).",
        "",
        "| policy | episodes | " + " | ".join(titles) + " |",
        "|---|---|" + "---|" * len(titles),
    ]
    for policy, row in events.items():
        cells = " | ".join(str(row[key]) for key, _, _, _ in EVENTS)
        lines.append(f"| {policy} | {row['episodes']} | {cells} |")
    return lines
