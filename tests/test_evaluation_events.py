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


def test_residual_corrections_are_summarised_only_for_policies_that_report_them():
    from agents.evaluation.corrections import markdown as corrections_markdown
    from agents.evaluation.corrections import summarize

    df = pd.DataFrame(
        [
            _row("residual", {"plans": 3, "correction_mean": 0.01, "correction_max": 0.05}),
            _row("residual", {"plans": 4, "correction_mean": 0.03, "correction_max": 0.2}),
            _row("residual", {"plans": 4, "correction_mean": float("nan")}),  # left out
            _row("expert", {"plans": 3}),
            _row("homing", None),
        ]
    )
    s = summarize(df)
    assert set(s) == {"residual"}
    assert s["residual"]["episodes"] == 2 and s["residual"]["max"] == 0.2
    assert s["residual"]["mean"] == pytest.approx(0.02) and s["residual"]["median"] == pytest.approx(0.02)
    assert "| residual | 2 | 0.0200 | 0.0200 |" in "\n".join(corrections_markdown(s))
    assert corrections_markdown({}) == [] and summarize(pd.DataFrame({"policy": ["x"]})) == {}
