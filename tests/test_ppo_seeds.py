"""benchmarks/ppo_seeds.py: rliable's aggregates over the runs x episodes score matrix of the training
seeds, and each seed's own median beside them."""

import numpy as np
import pandas as pd
import pytest

from benchmarks import ppo_seeds

pytest.importorskip("rliable")


def _rows(misses: dict[int, list[float]], episodes=None) -> dict[int, pd.DataFrame]:
    out = {}
    for seed, miss in misses.items():
        eps = episodes or [(1.0, 1.0, i) for i in range(len(miss))]
        out[seed] = pd.DataFrame(
            {
                "policy": "ppo",
                "r0_scale": [e[0] for e in eps],
                "v0_scale": [e[1] for e in eps],
                "seed": [e[2] for e in eps],
                "miss_distance": miss,
                "touched_down": 1,
                "touchdown_speed": 4.0,
            }
        )
    return out


def test_the_score_matrix_pairs_each_episode_across_seeds():
    rows = _rows({0: [1.0, 2.0, 3.0], 1: [4.0, 5.0, 6.0]})
    rows[1] = rows[1].iloc[::-1]  # another row order: the matrix still lines up the episodes
    assert np.array_equal(ppo_seeds.score_matrix(rows), [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    other = _rows({0: [1.0, 2.0], 1: [3.0, 4.0]})
    other[1]["seed"] = [0, 7]
    with pytest.raises(ValueError, match="different episodes"):
        ppo_seeds.score_matrix(other)


def test_the_iqm_is_over_every_episode_of_every_seed_not_over_the_seed_medians():
    rng = np.random.default_rng(0)
    misses = {s: list(rng.lognormal(1.0 + 0.3 * s, 0.8, size=40)) for s in range(3)}
    rows = _rows(misses)
    agg = ppo_seeds.rliable_figures(rows, reps=200)
    flat = np.sort(np.concatenate(list(misses.values())))
    q = len(flat) // 4
    assert agg["miss"]["iqm"]["point"] == pytest.approx(flat[q:-q].mean(), rel=1e-12)
    medians = sorted(np.median(m) for m in misses.values())
    assert agg["miss"]["iqm"]["point"] != pytest.approx(np.mean(medians), rel=1e-3)
    lo, hi = agg["miss"]["iqm"]["ci95"]
    assert lo < agg["miss"]["iqm"]["point"] < hi
    assert (agg["n_seeds"], agg["n_episodes"]) == (3, 40)
    figs = ppo_seeds.per_seed(rows, reps=200)
    for s, m in misses.items():
        assert figs[s]["median"] == pytest.approx(np.median(m))
        assert figs[s]["median_ci95"][0] <= figs[s]["median"] <= figs[s]["median_ci95"][1]


def test_the_committed_seed_set_aggregates(root):
    rows = ppo_seeds.load_seeds(root / "docs" / "results" / "ppo_seeds")
    assert ppo_seeds.score_matrix(rows).shape == (len(rows), 196)


def test_a_world_of_a_mismatch_study_is_read_per_seed(tmp_path):
    for seed, miss in ((0, [1.0, 2.0]), (1, [3.0, 5.0])):
        for world, shift in (("exact", 0.0), ("both", 10.0)):
            d = tmp_path / f"seed_{seed}" / world
            d.mkdir(parents=True)
            _rows({seed: [m + shift for m in miss]})[seed].to_csv(d / "results.csv", index=False)
    rows = ppo_seeds.load_seeds(tmp_path, "ppo", world="both")
    assert np.array_equal(ppo_seeds.score_matrix(rows), [[11.0, 12.0], [13.0, 15.0]])
    with pytest.raises(ValueError, match="found 0 seed_<n>/results.csv"):
        ppo_seeds.load_seeds(tmp_path, "ppo")  # the worlds are one level down
