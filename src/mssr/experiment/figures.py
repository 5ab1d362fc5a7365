"""The paper's figures (Fig. 8-11) as PNG files, drawn with matplotlib (optional).

:func:`draw_figures` draws them as matplotlib figures (name -> Figure, for a notebook or a test);
:func:`write_figures` saves them into a folder. Every figure uses matplotlib's constrained
layout, so axis labels and legends placed outside the axes stay inside the image.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from mssr.errors import ConfigurationError
from mssr.experiment.laser_map import laser_map_points
from mssr.experiment.metrics import ExperimentResult
from mssr.kinematics import wrap_angles
from mssr.sim.world import World

__all__ = ["draw_figures", "write_figures", "write_trajectory_comparison"]

#: PNG resolution, dots per inch
DPI = 110

#: what each estimator looks like in every figure: (label, colour, marker)
_ODOMETRY = ("odometry alone", "tab:red", ".")
_EKF = ("EKF with compass", "tab:blue", "+")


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


def _legend_outside(ax: Any) -> None:
    """The legend to the right of the axes, clear of the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)


def _r33_explanation(reference: str, window: int) -> str:
    if reference == "odometry":
        return (
            f"r33 = mean of (compass - encoder heading)^2 over the last {window} samples "
            "(eq. 13).\nIt grows because odometry's heading drifts away from the compass "
            "(wheel-radius\nmismatch and slip add up): the further the encoders drift, the "
            "less the EKF trusts the compass."
        )
    return (
        f"r33 = mean of (compass - EKF predicted heading)^2 over the last {window} samples "
        "(eq. 13 with\nthe prediction as reference): it stays near the compass noise while "
        "the EKF tracks the heading."
    )


def draw_figures(result: ExperimentResult) -> dict[str, Any]:
    """The paper's figures of ``result`` as matplotlib figures, by file name.

    ``paths.png`` (Fig. 8/11: true path, odometry, EKF, GPS fixes if any),
    ``deviation.png`` (Fig. 9/10a-b: deviation in x, y and theta over time),
    ``heading.png`` (Fig. 10c: absolute heading of the truth, odometry and the EKF),
    ``r33.png`` (the adaptive compass variance, with why it grows) and, when the run has
    laser scans, ``laser_map.png`` (scans placed with the EKF poses, and with odometry for
    comparison). Close them with ``matplotlib.pyplot.close``. Needs matplotlib
    (ConfigurationError when it is missing).
    """
    plt = _pyplot()
    rec = result.recording
    est = result.estimates
    truth = rec.truth
    t = rec.t
    room = rec.config.room
    out: dict[str, Any] = {}

    fig, ax = plt.subplots(figsize=(8.6, 5.2), layout="constrained")
    _draw_room(ax, room, label="walls")
    ax.plot(truth[:, 0], truth[:, 1], "k-", lw=1.2, label="true path")
    for poses, (label, colour, marker) in ((est.odometry, _ODOMETRY), (est.ekf, _EKF)):
        ax.plot(poses[:, 0], poses[:, 1], marker, ms=2 if marker == "." else 3, color=colour,
                label=label)
    fixes = np.all(np.isfinite(rec.gps_xy), axis=1)
    if fixes.any():
        fused = "fused" if rec.config.gps_variance is not None else "not fused"
        ax.plot(rec.gps_xy[fixes, 0], rec.gps_xy[fixes, 1], "x", ms=3, color="tab:green",
                alpha=0.6, label=f"GPS fixes ({fused})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("True path and its estimates (Fig. 8 / 11)")
    _legend_outside(ax)
    out["paths.png"] = fig

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True, layout="constrained")
    labels = ("x deviation [m]", "y deviation [m]", "heading deviation [deg]")
    for i, axi in enumerate(axes):
        for poses, (label, colour, _) in ((est.odometry, _ODOMETRY), (est.ekf, _EKF)):
            d = poses[:, i] - truth[:, i]
            if i == 2:
                d = np.degrees(wrap_angles(np.ascontiguousarray(d)))
            axi.plot(t, d, color=colour, lw=1, label=label)
        axi.axhline(0.0, color="k", lw=0.5)
        axi.set_ylabel(labels[i])
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Deviation from the true path (Fig. 9 / 10)")
    out["deviation.png"] = fig

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.plot(t, np.degrees(np.unwrap(truth[:, 2])), "k-", lw=1.2, label="true heading")
    for poses, (label, colour, _) in ((est.odometry, _ODOMETRY), (est.ekf, _EKF)):
        ax.plot(t, np.degrees(np.unwrap(poses[:, 2])), color=colour, lw=1, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("heading [deg], unwrapped")
    ax.set_title("Absolute heading (Fig. 10c)")
    ax.legend(fontsize=8)
    out["heading.png"] = fig

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.semilogy(t, est.r33, lw=1)
    ax.axhline(rec.config.r33_floor, color="k", ls=":", lw=0.8, label="floor (compass accuracy)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("r33 [rad²]")
    ax.set_title("Adaptive compass variance, eq. (13)")
    ax.legend(fontsize=8, loc="lower right")
    # Below the time axis, where constrained layout keeps it inside the image.
    fig.supxlabel(_r33_explanation(rec.config.r33_reference, rec.config.r33_window),
                  fontsize=7.5, x=0.02, ha="left", multialignment="left")
    out["r33.png"] = fig

    if rec.laser_steps.shape[0]:
        fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), sharex=True, sharey=True,
                                 layout="constrained")
        for axi, poses, title in ((axes[0], est.ekf, "EKF"), (axes[1], est.odometry,
                                                                  "odometry")):
            pts = laser_map_points(rec, poses)
            axi.plot(pts[:, 0], pts[:, 1], ".", ms=0.5, color="tab:gray",
                     label="laser returns")
            axi.plot(poses[:, 0], poses[:, 1], "-", lw=0.8, color="tab:blue",
                     label="robot path (the poses the scans are placed with)")
            _draw_room(axi, room, "k--", 0.6, label="true walls")
            axi.set_aspect("equal")
            axi.set_title(f"Laser map from {title} poses")
            axi.set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=3,
                   fontsize=8, markerscale=12)
        out["laser_map.png"] = fig
    return out


def write_figures(result: ExperimentResult, directory: str | os.PathLike[str]) -> list[str]:
    """Write :func:`draw_figures` as PNG files into ``directory``; returns their paths."""
    plt = _pyplot()
    out_dir = os.fspath(directory)
    os.makedirs(out_dir, exist_ok=True)
    written: list[str] = []
    for name, fig in draw_figures(result).items():
        p = os.path.join(out_dir, name)
        try:
            fig.savefig(p, dpi=DPI)
        finally:
            plt.close(fig)
        written.append(p)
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
    fig, ax = plt.subplots(figsize=(9, 5.2), layout="constrained")
    _draw_room(ax, rec.config.room, label="walls")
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
    _legend_outside(ax)
    path = os.path.join(out_dir, "trajectories.png")
    try:
        fig.savefig(path, dpi=DPI)
    finally:
        plt.close(fig)
    return path
