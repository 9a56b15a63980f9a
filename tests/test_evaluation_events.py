"""Guidance events counted from the expert's per-episode stats, into summary.json and report.md."""

import json

import pandas as pd
import pytest

from agents.evaluation.events import count_events, markdown


def _row(policy, stats):
    return {"policy": policy, "policy_stats": json.dumps(stats) if stats is not None else ""}


def test_events_are_counted_per_policy_and_only_for_policies_that_report_them():
    df = pd.DataFrame(
        [
            _row("expert", {"target_reachable": True, "fell_back_to_min_landing_error": False, "plan_failures": 0}),
            _row("expert", {"target_reachable": False, "fell_back_to_min_landing_error": True, "plan_failures": 2}),
            _row("expert", {"target_reachable": False, "fallback_law_used": True, "plan_failures": 0}),
            _row("homing", None),
            _row("ppo", {"something_else": 1}),
        ]
    )
    ev = count_events(df)
    assert set(ev) == {"expert"}
    assert ev["expert"] == {
        "episodes": 3,
        "target_unreachable": 2,
        "min_landing_error": 1,
        "fallback_law": 1,
        "plan_failures": 1,
    }
    md = "\n".join(markdown(ev))
    assert "| expert | 3 | 2 | 1 | 1 | 1 |" in md
    assert markdown({}) == []


@pytest.mark.slow  # about 25 s: the far start's fallback plans
def test_expert_episode_reports_its_guidance_events():
    """A real expert episode from a far start: the event keys are recorded and counted."""
    import gymnasium as gym

    import agents
    from agents.evaluation import Task, run_episode

    env = gym.make("TitanParafoil-v0", wind="none", r0=(300.0, 300.0, 183.0))
    policy = agents.load_policy("expert", env)
    row, _ = run_episode(env, policy, Task("expert", 1.0, 1.0, 0, 0, "none", 200.0, False))
    ev = count_events(pd.DataFrame([row]))
    assert ev["expert"]["episodes"] == 1
    assert ev["expert"]["target_unreachable"] == 1
