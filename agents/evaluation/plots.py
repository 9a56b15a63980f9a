"""Figures of an evaluation, drawn from saved results only (Agg backend, PNG): the median-miss
heatmap per policy, the miss box plot and CDF, and the trajectories of the recorded cells."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .results import trajectory_key

logger = logging.getLogger(__name__)


def _factors() -> tuple:
    from titan_env.scenarios import FACTORS

    return tuple(float(f) for f in FACTORS)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def heatmap(df: pd.DataFrame, policy: str, path: Path) -> None:
    """Median miss over the 7 x 7 grid; cells without episodes stay blank."""
    factors = _factors()
    grid = np.full((len(factors), len(factors)), np.nan)
    ok = df[(df["policy"] == policy) & (df["failed"] == 0)]
    for (r0, v0), cell in ok.groupby(["r0_scale", "v0_scale"]):
        if r0 in factors and v0 in factors:
            grid[factors.index(r0), factors.index(v0)] = np.median(cell["miss_distance"])
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", cmap="viridis")
    ax.set_xticks(range(len(factors)), [f"{f:g}" for f in factors])
    ax.set_yticks(range(len(factors)), [f"{f:g}" for f in factors])
    ax.set_xlabel("v0 scale")
    ax.set_ylabel("r0 scale")
    for i in range(len(factors)):
        for j in range(len(factors)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.1f}", ha="center", va="center", fontsize=7, color="w")
    fig.colorbar(im, ax=ax, label="median miss [m]")
    ax.set_title(f"{policy}: median miss distance")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def distribution(df: pd.DataFrame, policies: list[str], path_box: Path, path_cdf: Path) -> None:
    data = [df.loc[(df["policy"] == p) & (df["failed"] == 0), "miss_distance"].to_numpy(float) for p in policies]
    fig, ax = plt.subplots(figsize=(1.4 * len(policies) + 2, 4))
    ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
    ax.set_xticks(range(1, len(policies) + 1), policies)
    ax.set_ylabel("miss distance [m]")
    if all(d.size and d.min() > 0 for d in data):
        ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path_box, dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for p, d in zip(policies, data):
        if d.size:
            x = np.sort(d)
            ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=p)
    ax.set_xlabel("miss distance [m]")
    ax.set_ylabel("fraction of landings")
    ax.set_xscale("symlog", linthresh=1.0)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path_cdf, dpi=100)
    plt.close(fig)


def trajectories_figure(
    trajectories: dict[str, np.ndarray], policies: list[str], r0: float, v0: float, seed: int, path: Path
) -> bool:
    found = [
        (p, trajectories[trajectory_key(p, r0, v0, seed)])
        for p in policies
        if trajectory_key(p, r0, v0, seed) in trajectories
    ]
    if not found:
        return False
    fig = plt.figure(figsize=(11, 4.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for p, tr in found:
        ax3.plot(tr[:, 1], tr[:, 2], tr[:, 3], label=p)
        ax2.plot(tr[:, 1], tr[:, 2], label=p)
        ax2.plot(tr[-1, 1], tr[-1, 2], "x", color=ax2.lines[-1].get_color())
    ax3.scatter([0], [0], [0], color="k", marker="*", s=60)
    ax3.set_xlabel("East [m]")
    ax3.set_ylabel("North [m]")
    ax3.set_zlabel("Up [m]")
    ax2.plot(0, 0, "k*", ms=10, label="target")
    ax2.set_xlabel("East [m]")
    ax2.set_ylabel("North [m]")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(f"r0 x {r0:g}, v0 x {v0:g}, seed {seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def make_all(df: pd.DataFrame, trajectories: dict[str, np.ndarray], out: Path) -> list[str]:
    """Every figure of the report; returns their file names relative to ``out``."""
    policies = list(dict.fromkeys(df["policy"]))
    names = []
    for p in policies:
        name = f"heatmap_{_safe(p)}.png"
        heatmap(df, p, out / name)
        names.append(name)
    distribution(df, policies, out / "miss_box.png", out / "miss_cdf.png")
    names += ["miss_box.png", "miss_cdf.png"]
    cases = sorted({tuple(k.split("|")[1:]) for k in trajectories}, key=lambda c: (float(c[0]), float(c[1]), int(c[2])))
    for r0s, v0s, seeds in cases:
        name = f"trajectories_r0_{r0s}_v0_{v0s}_seed_{seeds}.png"
        if trajectories_figure(trajectories, policies, float(r0s), float(v0s), int(seeds), out / name):
            names.append(name)
    return names
