"""Figures 5-13 of the paper and an SCvx convergence plot, remade from saved results only.

``plot_all(out_dir)`` reads ``solution.npz`` (and ``sensitivity.npz`` if present) written by
``python -m guidance.paper`` and writes PNG files next to them.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

ENU = ("Easting", "Northing", "Up")


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _figure(written: list[Path], path: Path):
    written.append(path)
    return plt.subplots(figsize=(6.4, 4.2))


def _state_figures(out: Path, s, written: list[Path]) -> None:
    """Figures 5-9: position and velocity components and norms, the quaternion."""
    t, r, v, q = s["t"], s["r_I"], s["v_I"], s["q"]
    for arr, unit, name, title in (
        (r, "m", "fig05_position_components.png", "Position"),
        (v, "m/s", "fig06_velocity_components.png", "Velocity"),
    ):
        fig, ax = _figure(written, out / name)
        for i, st in enumerate(("b-", "k--", "r-")):
            ax.plot(t, arr[:, i], st, lw=2, label=ENU[i])
        ax.set(xlabel="Time (s)", ylabel=f"{title} ({unit})", title=f"{title} components vs time")
        ax.grid(True)
        ax.legend()
        _save(fig, written[-1])
    for arr, unit, name, title in (
        (r, "m", "fig07_position_norm.png", "Position"),
        (v, "m/s", "fig08_velocity_norm.png", "Velocity"),
    ):
        fig, ax = _figure(written, out / name)
        ax.plot(t, np.linalg.norm(arr, axis=1), lw=2)
        ax.set(xlabel="Time (s)", ylabel=f"|{title.lower()}| ({unit})", title=f"{title} vs time")
        ax.grid(True)
        _save(fig, written[-1])
    fig, ax = _figure(written, out / "fig09_quaternion.png")
    for i in range(4):
        ax.plot(t, q[:, i], marker="o", ms=3, label=f"q{i}")
    ax.plot(t, np.linalg.norm(q, axis=1), "k:", label="|q|")
    ax.set(xlabel="Time (s)", ylabel="Quaternion q_B|G", title="Quaternion attitude profile")
    ax.grid(True)
    ax.legend()
    _save(fig, written[-1])


def _trajectory_figures(out: Path, s, written: list[Path]) -> None:
    """Figures 10-11 (in-plane with the force direction, 3D), the force norm and the rates."""
    t, r, w, F = s["t"], s["r_I"], s["omega_B"], s["F_I"]
    fig, ax = _figure(written, out / "fig10_trajectory_in_plane.png")
    ax.plot(r[:, 0], r[:, 2], "b-", label="trajectory")
    Fd = F / np.maximum(np.linalg.norm(F, axis=1, keepdims=True), 1e-9)
    ax.quiver(r[:, 0], r[:, 2], Fd[:, 0], Fd[:, 2], color="r", angles="xy", scale=25, label="force direction")
    ax.set(xlabel="Easting (m)", ylabel="Up (m)", title="Flight trajectory (in-plane)")
    ax.grid(True)
    ax.legend()
    _save(fig, written[-1])
    written.append(out / "fig11_trajectory_out_of_plane.png")
    fig = plt.figure(figsize=(6.4, 5.0))
    ax3 = fig.add_subplot(projection="3d")
    ax3.plot(r[:, 0], r[:, 1], r[:, 2], "b-")
    ax3.scatter(r[:, 0], r[:, 1], r[:, 2], s=6)
    ax3.set(xlabel="Easting (m)", ylabel="Northing (m)", zlabel="Up (m)", title="Flight trajectory (3D)")
    _save(fig, written[-1])
    fig, ax = _figure(written, out / "fig_force_norm.png")
    ax.plot(t, np.linalg.norm(F, axis=1), lw=2)
    ax.set(xlabel="Time (s)", ylabel="|F| (N)", title="Aerodynamic force norm vs time")
    ax.grid(True)
    _save(fig, written[-1])
    fig, ax = _figure(written, out / "fig_angular_velocity.png")
    for i, lab in enumerate(("omega_x", "omega_y", "omega_z")):
        ax.plot(t, w[:, i], lw=2, label=lab)
    ax.set(xlabel="Time (s)", ylabel="Angular velocity (rad/s)", title="Angular velocity components vs time")
    ax.grid(True)
    ax.legend()
    _save(fig, written[-1])


def _convergence_figure(out: Path, s, written: list[Path]) -> None:
    fig, ax = _figure(written, out / "scvx_convergence.png")
    it = np.arange(1, s["history_step"].size + 1)
    ax.semilogy(it, np.maximum(s["history_virtual_control"], 1e-300), "o-", label="||nu||_1")
    ax.semilogy(it, s["history_step"], "s-", label="step size")
    ax.semilogy(it, np.maximum(s["history_defect"], 1e-300), "^-", label="defect")
    ax.set(xlabel="SCvx iteration", ylabel="scaled units", title="SCvx convergence")
    ax.grid(True, which="both")
    ax.legend()
    _save(fig, written[-1])


def _sensitivity_figures(out: Path, written: list[Path]) -> None:
    """Figures 12-13 from sensitivity.npz, when the run solved the 13 cases."""
    sens_path = out / "sensitivity.npz"
    if not sens_path.exists():
        return
    z = np.load(sens_path)
    for key, unit, name, title in (
        ("r_I", "m", "fig12_sensitivity_position.png", "Position"),
        ("v_I", "m/s", "fig13_sensitivity_velocity.png", "Velocity"),
    ):
        written.append(out / name)
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
        for c in range(z["t"].shape[0]):
            rs, vs = float(z["r0_scale"][c]), float(z["v0_scale"][c])
            col = 0 if vs == 1.0 and rs != 1.0 else 1
            lab = f"r0 x{rs:g}" if col == 0 else f"v0 x{vs:g}"
            if rs == 1.0 and vs == 1.0:
                for a in axes:
                    a.plot(z["t"][c], np.linalg.norm(z[key][c], axis=1), "k-", lw=2.5, label="nominal")
                continue
            axes[col].plot(z["t"][c], np.linalg.norm(z[key][c], axis=1), label=lab)
        for a, what in zip(axes, ("initial position", "initial velocity")):
            a.set(xlabel="Time (s)", ylabel=f"|{title.lower()}| ({unit})", title=f"{title} profile, varying {what}")
            a.grid(True)
            a.legend(fontsize=7)
        _save(fig, written[-1])


def plot_all(out_dir: str | Path) -> list[Path]:
    """Every figure from the saved results in ``out_dir``; returns the files written."""
    out = Path(out_dir)
    s = np.load(out / "solution.npz")
    written: list[Path] = []
    _state_figures(out, s, written)
    _trajectory_figures(out, s, written)
    _convergence_figure(out, s, written)
    _sensitivity_figures(out, written)
    return written
