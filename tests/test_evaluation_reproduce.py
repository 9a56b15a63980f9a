"""Committed reports reproduce: episodes re-flown with today's code give their rows exactly.

The committed reports under docs/results/ were flown on the paper's eq. 27 atmosphere (the default
until the Huygens atmosphere of issue 15); ``AtmosphereParams.paper()`` is that model where it
exists. When the reports are re-made on another model, change ``_report_atmosphere``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import pytest

import agents
from agents.evaluation import DETERMINISTIC_COLUMNS, Task, episode_seed, read_results, run_episode
from titan_env import ENV_ID
from titan_env.core.params import AtmosphereParams

# (report folder, wind, policy, r0_scale, v0_scale, seed index)
ROWS = [
    ("titan_paper_grid", "titan", "homing", 1.0, 1.0, 0),
    ("titan_paper_grid", "titan", "unguided", 0.8, 1.0, 1),
    ("still_air_full_grid", "none", "homing", 1.2, 0.8, 0),
]


def _report_atmosphere() -> AtmosphereParams:
    paper = getattr(AtmosphereParams, "paper", None)
    return paper() if paper is not None else AtmosphereParams()


# The homing law of those reports planned on hand-set figures (now derived from the model, issue 15).
REPORT_POLICY_KWARGS = {
    "homing": {"glide_ratio_trim": 1.29, "glide_ratio_brakes": 1.11, "glide_ratio_turn": 1.10, "turn_radius": 28.0}
}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.mark.parametrize("folder, wind, policy, r0, v0, seed", ROWS)
def test_committed_row_is_reproduced_exactly(root, folder, wind, policy, r0, v0, seed):
    committed = read_results(root / "docs" / "results" / folder / "results.csv")
    want = committed[
        (committed["policy"] == policy)
        & (committed["r0_scale"] == r0)
        & (committed["v0_scale"] == v0)
        & (committed["seed"] == seed)
    ]
    assert len(want) == 1
    want = want.iloc[0]
    env = gym.make(ENV_ID, wind=wind, max_time=200.0, atmosphere=_report_atmosphere())
    task = Task(policy, r0, v0, seed, episode_seed(0, r0, v0, seed), wind, 200.0, False)
    assert task.episode_seed == want["episode_seed"]
    row, _ = run_episode(env, agents.load_policy(policy, env, **REPORT_POLICY_KWARGS.get(policy, {})), task)
    diff = {c: (row[c], want[c]) for c in DETERMINISTIC_COLUMNS if not _same(row[c], want[c])}
    assert not diff, f"{folder} {policy} r0x{r0:g} v0x{v0:g} seed {seed}: (now, committed) {diff}"


@pytest.mark.slow
def test_an_expert_row_does_not_depend_on_the_episodes_flown_before():
    if "expert" not in agents.available_policies():
        pytest.skip("policy 'expert' is not registered")
    from agents.evaluation import EpisodeRunner

    def task(r0, v0):
        return Task("expert", r0, v0, 0, episode_seed(0, r0, v0, 0), "titan", 200.0, False)

    runner = EpisodeRunner()
    first, _ = runner.run(task(1.0, 0.9))
    runner.run(task(1.0, 0.95))
    again, _ = runner.run(task(1.0, 0.9))
    diff = {c: (first[c], again[c]) for c in DETERMINISTIC_COLUMNS if not _same(first[c], again[c])}
    assert not diff, diff
