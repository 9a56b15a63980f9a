"""Training-curve plot of a run directory: ``python -m agents.training.plots RUN_DIR [--out PNG]``.

Reads the run's ``logs/progress.csv`` (SB3's logger: episode reward and the miss distance of the
training episodes that touched down) and ``eval/evaluations.npz`` (EvalCallback on the held-out
paper cells), so the plot is remade from saved data alone.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def plot_training(run_dir: str | Path, out: str | Path | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    run = Path(run_dir)
    progress = run / "logs" / "progress.csv"
    if not progress.exists():
        raise ValueError(f"{progress} does not exist; allowed: a run directory written by train.py")
    df = pd.read_csv(progress)
    k, shaped = _options(run)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    t = df["time/total_timesteps"]
    if "rollout/miss_distance" in df:
        axes[0].plot(t, df["rollout/miss_distance"], lw=1, label="training episodes (random starts)")
    ev = run / "eval" / "evaluations.npz"
    if ev.exists():
        d = np.load(ev)
        axes[1].plot(d["timesteps"], d["results"].mean(axis=1), "o-", label="held-out paper cells (mean, env reward)")
    if "rollout/ep_rew_mean" in df:
        label = "training episodes" + (" (shaped reward)" if shaped else "")
        axes[1].plot(t, df["rollout/ep_rew_mean"], lw=1, alpha=0.7, label=label)
    axes[0].set_ylabel("miss distance [m]")
    axes[1].set_ylabel("episode reward")
    for ax in axes:
        ax.set_xlabel("environment steps" if k == 1 else f"decisions (env steps of {k} control steps)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"training curve: {run.name}")
    fig.tight_layout()
    out = Path(out) if out is not None else run / "training_curve.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _options(run: Path) -> tuple[int, bool]:
    """(decision interval, shaping on) of the run's agent.json (or best/'s); (1, False) without one."""
    import json

    for meta in (run / "agent.json", run / "best" / "agent.json"):
        if meta.is_file():
            m = json.loads(meta.read_text())
            shaped = m.get("shaping_gamma") is not None and bool(m.get("shaping_weight", 1.0))
            return int(m.get("decision_interval", 1)), shaped
    return 1, False


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    print(plot_training(a.run_dir, a.out))


if __name__ == "__main__":
    main()
