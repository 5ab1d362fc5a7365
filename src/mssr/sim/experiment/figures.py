"""The paper's figures (Fig. 8-11) as PNG files, drawn with matplotlib (optional)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from mssr.errors import ConfigurationError
from mssr.kinematics import wrap_angles
from mssr.sim.experiment.laser_map import laser_map_points
from mssr.sim.experiment.metrics import ExperimentResult
from mssr.sim.world import World

__all__ = ["write_figures", "write_trajectory_comparison"]


def _pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (ConfigurationError when it is not installed)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ConfigurationError(
            "writing figures needs matplotlib: pip install 'mssr[plot]'"
        ) from exc
    return plt


def _draw_room(ax: Any, room: tuple[float, float], style: str = "k-", lw: float = 1.5,
               label: str | None = None) -> None:
    """The room's four walls as a closed outline."""
    xmin, ymin, xmax, ymax = World.rectangle(*room).bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], style, lw=lw,
            label=label)

def write_figures(result: ExperimentResult, directory: str | os.PathLike[str]) -> list[str]:
    """Write the paper's figures as PNG files into ``directory``; returns their paths.

    ``paths.png`` (Fig. 8/11: true path, odometry, EKF, GPS fixes if any),
    ``deviation.png`` (Fig. 9/10: deviation in x, y and theta over time), ``r33.png`` (the
    adaptive compass variance) and, when the run has laser scans, ``laser_map.png`` (scans
    placed with the EKF poses, and with
    odometry for comparison). Needs matplotlib (ConfigurationError when it is missing).
    """
    plt = _pyplot()
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    rec = result.recording
    est = result.estimates
    truth = rec.truth
    t = rec.t
    written: list[str] = []

    def save(fig: Any, name: str) -> None:
        p = os.path.join(out_dir, name)
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    fig, ax = plt.subplots(figsize=(7, 5.5))
    _draw_room(ax, rec.config.room)
    ax.plot(truth[:, 0], truth[:, 1], "k-", lw=1.2, label="true path")
    ax.plot(est.odometry[:, 0], est.odometry[:, 1], ".", ms=2, color="tab:red",
            label="odometry alone")
    ax.plot(est.ekf[:, 0], est.ekf[:, 1], "+", ms=3, color="tab:blue", label="EKF with compass")
    fixes = np.all(np.isfinite(rec.gps_xy), axis=1)
    if fixes.any():
        fused = "fused" if rec.config.gps_variance is not None else "not fused"
        ax.plot(rec.gps_xy[fixes, 0], rec.gps_xy[fixes, 1], "x", ms=3, color="tab:green",
                alpha=0.6, label=f"GPS fixes ({fused})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("True path and its estimates (Fig. 8 / 11)")
    ax.legend(loc="upper right", fontsize=8)
    save(fig, "paths.png")

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = ("x deviation [m]", "y deviation [m]", "heading deviation [deg]")
    for i, axi in enumerate(axes):
        for poses, lab, col in (
            (est.odometry, "odometry", "tab:red"),
            (est.ekf, "EKF", "tab:blue"),
        ):
            d = poses[:, i] - truth[:, i]
            if i == 2:
                d = np.degrees(wrap_angles(np.ascontiguousarray(d)))
            axi.plot(t, d, color=col, lw=1, label=lab)
        axi.axhline(0.0, color="k", lw=0.5)
        axi.set_ylabel(labels[i])
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Deviation from the true path (Fig. 9 / 10)")
    save(fig, "deviation.png")

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.semilogy(t, est.r33, lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("r33 [rad²]")
    ax.set_title("Adaptive compass variance, eq. (13)")
    save(fig, "r33.png")

    if rec.laser_steps.shape[0]:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharex=True, sharey=True)
        for axi, poses, title in ((axes[0], est.ekf, "EKF poses"),
                                  (axes[1], est.odometry, "odometry poses")):
            pts = laser_map_points(rec, poses)
            axi.plot(pts[:, 0], pts[:, 1], ",", color="tab:gray")
            axi.plot(poses[:, 0], poses[:, 1], "-", lw=0.8, color="tab:blue")
            _draw_room(axi, rec.config.room, "k--", 0.6)
            axi.set_aspect("equal")
            axi.set_title(f"Laser map from {title}")
            axi.set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        save(fig, "laser_map.png")
    return written


def write_trajectory_comparison(
    with_ekf: ExperimentResult,
    without_ekf: ExperimentResult,
    directory: str | os.PathLike[str],
) -> str:
    """Fig. 11: the true trajectories of the robot steered with and without the EKF.

    ``with_ekf`` and ``without_ekf`` are runs of the same path with ``steer_by="ekf"`` and
    ``"odometry"``. Writes ``trajectories.png`` (dots: without the EKF; pluses: with it, as in
    the paper) and returns its path. Needs matplotlib.
    """
    plt = _pyplot()
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    rec = with_ekf.recording
    fig, ax = plt.subplots(figsize=(7, 5.5))
    _draw_room(ax, rec.config.room)
    p = rec.path_points
    if rec.meta.get("path_closed", False):
        p = np.vstack([p, p[:1]])
    ax.plot(p[:, 0], p[:, 1], "k--", lw=1.0, label="predefined path")
    for res, marker, colour, label in (
        (without_ekf, ".", "tab:red", "without EKF"),
        (with_ekf, "+", "tab:blue", "with EKF"),
    ):
        tr = res.tracking
        t = res.recording.truth
        ax.plot(t[:, 0], t[:, 1], marker, ms=3, color=colour,
                label=f"{label} (RMS off path {tr.rmse_m:.3f} m)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Trajectories along a predefined path with and without EKF (Fig. 11)")
    ax.legend(loc="upper right", fontsize=8)
    path = os.path.join(out_dir, "trajectories.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
