"""The paper's sensitivity study (Table 4, MODEL_NOTES section 5) and the nominal start.

Initial position and velocity are each scaled by the factors below: one at a time (the paper's
13 distinct cells) or all combinations (the 7 x 7 grid).
"""

from __future__ import annotations

import numpy as np

NOMINAL_R0_ENU = np.array([9.0, -7.0, 183.0])  # [m], East North Up, target at the origin (Table 3)
NOMINAL_V0_ENU = np.array([9.0, 0.0, -8.0])  # [m/s], East North Up (Table 3)
FACTORS = (0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2)


def paper_cells() -> list[tuple[float, float]]:
    """The 13 one-at-a-time cells (r0_scale, v0_scale): nominal, then r0 scaled, then v0 scaled."""
    cells = [(1.0, 1.0)]
    cells += [(f, 1.0) for f in FACTORS if f != 1.0]
    cells += [(1.0, f) for f in FACTORS if f != 1.0]
    return cells


def full_grid() -> list[tuple[float, float]]:
    """All 49 cells (r0_scale, v0_scale) of the 7 x 7 grid, r0 major."""
    return [(fr, fv) for fr in FACTORS for fv in FACTORS]


def grid(name: str) -> list[tuple[float, float]]:
    """``"paper"`` (13 cells) or ``"full"`` (49 cells)."""
    if name == "paper":
        return paper_cells()
    if name == "full":
        return full_grid()
    raise ValueError(f"grid = {name!r} is unknown; allowed: 'paper', 'full'")
