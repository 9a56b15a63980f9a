"""The pieces of the speed and mismatch benchmarks that compute something: the polyhedral outer box
of a cone program (``benchmarks.subproblem_floor``), the cross-run pairing of a policy and its
variant (``benchmarks.paired_landings``) and the one-effect worlds (``benchmarks.truth_effects``)."""

import dataclasses

import clarabel
import numpy as np
import pandas as pd
import scipy.sparse as sp

from benchmarks.paired_landings import paired
from benchmarks.subproblem_floor import polyhedral
from benchmarks.truth_effects import WORLDS
from titan_physics.truth import STRUCTURAL_SPREADS, TruthSpreads


def test_the_polyhedral_program_boxes_each_cone():
    """min -x1 - x2 s.t. x0 = 1, ||(x1, x2)|| <= x0: the box |x_i| <= x0 is its outer bound, with
    the optimum at (1, 1, 1) instead of the cone's (1, 1/sqrt2, 1/sqrt2)."""
    A = sp.csc_matrix(np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]))
    b = np.array([1.0, 0, 0, 0])
    cones = [clarabel.ZeroConeT(1), clarabel.SecondOrderConeT(3)]
    P = sp.csc_matrix((3, 3))
    q = np.array([0.0, -1.0, -1.0])
    _, _, Aeq, beq, G, h = polyhedral(P, q, A, b, cones)
    assert Aeq.shape == (1, 3) and beq.tolist() == [1.0]
    assert G.shape == (4, 3) and np.all(h == 0.0)
    x = np.array([1.0, 1.0, 1.0])
    assert np.all(G @ x <= h + 1e-12)  # the box's corner is feasible
    assert np.any(G @ np.array([1.0, 1.01, 0.0]) > h)  # beyond the box is not


def test_a_variant_pairs_with_its_policy_across_runs():
    rows = {"r0_scale": [1.0, 1.0], "v0_scale": [1.0, 0.9], "seed": [0, 0], "touched_down": [1, 1]}
    before = pd.DataFrame(rows | {"miss_distance": [1.0, 2.0], "final_e": [0.0, 0.0], "final_n": [1.0, 2.0]})
    after = pd.DataFrame(rows | {"miss_distance": [1.5, 2.0], "final_e": [0.0, 0.0], "final_n": [1.5, 2.0]})
    r = paired(before, after)
    assert r["pairs"] == 2 and r["mean"] == 0.25 and r["max_abs"] == 0.5 and r["max_touchdown_gap"] == 0.5


def test_each_one_effect_world_has_one_effect_of_the_structural_preset():
    preset = {f.name: getattr(STRUCTURAL_SPREADS, f.name) for f in dataclasses.fields(TruthSpreads)}
    assert WORLDS["exact"].is_design and WORLDS["structural"].spreads == STRUCTURAL_SPREADS
    for name in ("twist", "brake-lag", "asymmetry", "latency"):
        on = {
            f.name for f in dataclasses.fields(TruthSpreads) if getattr(WORLDS[name].spreads, f.name) not in (None, 0.0)
        }
        assert len(on) == 1 and all(getattr(WORLDS[name].spreads, k) == preset[k] for k in on), name
    assert WORLDS["rate-dead-band"].spreads == TruthSpreads(
        rate_limit=STRUCTURAL_SPREADS.rate_limit, dead_band=STRUCTURAL_SPREADS.dead_band
    )
