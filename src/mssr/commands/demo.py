"""``mssr demo``: the paper's localisation experiment (Section IV), odometry alone vs the EKF.

The robot follows a rounded rectangle (or the curve of ``--path FILE.csv``) at the paper's
speeds; the results table compares odometry alone with the EKF fusing the compass (adaptive
r33). ``--plot-dir`` writes the paper's figures and the laser map, ``--record`` the
measurements for ``mssr replay``, ``--json`` prints one JSON object with keys ``odometry``
and ``ekf``.

``--source devices`` (the default) starts the simulated MSSR boards, LMS 221 and GPS on
virtual serial pairs and reads everything through the real drivers
(:class:`mssr.sim.experiment.rig.SimulatedRig`); ``--source inprocess`` simulates the sensors
directly (:class:`mssr.sim.experiment.InProcessSource`).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from typing import Any

from mssr.control import Path, Reading
from mssr.errors import ConfigurationError
from mssr.fusion.pipeline import FusionStep
from mssr.sim.experiment import (
    ExperimentConfig,
    ExperimentResult,
    run_experiment,
    write_figures,
    write_laser_map,
    write_trajectory_comparison,
)

SOURCES = ("devices", "inprocess")


def register(sub: Any) -> None:
    """Add the ``demo`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        "demo", help="simulate the paper's experiment: odometry alone vs EKF with compass"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--laps", type=int, default=3, help="laps of the closed path (default 3)")
    p.add_argument(
        "--path",
        metavar="CSV",
        help="follow this curve instead of the rounded rectangle (CSV of x,y waypoints in m)",
    )
    p.add_argument("--closed", action="store_true", help="treat the --path curve as a loop")
    p.add_argument(
        "--room",
        nargs=2,
        type=float,
        metavar=("W", "H"),
        default=(8.0, 6.0),
        help="size of the rectangular room, m (default 8 6)",
    )
    p.add_argument("--no-landmarks", action="store_true", help="no poles in the room")
    p.add_argument(
        "--r33-reference",
        choices=("odometry", "prediction"),
        default="odometry",
        help="heading the compass is compared with in eq. (13): the encoders' (the paper, "
        "default) or the EKF's prediction",
    )
    p.add_argument(
        "--fuse-gps",
        type=float,
        metavar="VAR",
        help="fuse GPS fixes with this variance per axis, m^2 (default: record, not fuse)",
    )
    p.add_argument(
        "--realtime",
        type=float,
        default=0.0,
        metavar="FACTOR",
        help="pace simulated time: 1 = real time, 2 = twice as fast (default 0: flat out)",
    )
    p.add_argument("--plot-dir", metavar="DIR", help="write the figures (PNG) into DIR")
    p.add_argument("--record", metavar="FILE", help="save the measurements (.npz) for replay")
    p.add_argument(
        "--source",
        choices=SOURCES,
        default=SOURCES[0],
        help="devices: real drivers talking to device simulators on virtual serial pairs "
        "(default); inprocess: sensors simulated directly",
    )
    p.add_argument(
        "--compare-steering",
        action="store_true",
        help="drive the path a second time steered by odometry alone (the paper's Fig. 11: "
        "with and without EKF); doubles the run time",
    )
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


class _Progress:
    """Prints a progress line on stderr about every 10 % of the path."""

    def __init__(self, total_steps_guess: int) -> None:
        self.every = max(1, total_steps_guess // 10)

    def __call__(self, k: int, r: Reading, st: FusionStep) -> None:
        if k % self.every == 0:
            x, y, th = st.ekf
            print(
                f"  t={r.t:7.1f} s  EKF pose ({x:6.2f} m, {y:6.2f} m, {th:+.3f} rad)  "
                f"r33={st.r33:.2e}",
                file=sys.stderr,
                flush=True,
            )


def _outputs(result: ExperimentResult, directory: str) -> list[str]:
    """The occupancy map (always) and the figures (when matplotlib is installed)."""
    written = write_laser_map(result, directory)
    try:
        written += write_figures(result, directory)
    except ConfigurationError as exc:  # matplotlib missing: the map and tables still stand
        print(f"mssr: figures skipped: {exc}", file=sys.stderr)
    return written


def run(args: argparse.Namespace) -> int:
    """Run the experiment and print the table (or JSON); returns 0."""
    config = ExperimentConfig(
        seed=args.seed,
        laps=args.laps,
        room=(args.room[0], args.room[1]),
        landmarks=not args.no_landmarks,
        realtime_factor=args.realtime,
        r33_reference=args.r33_reference,
        gps_variance=args.fuse_gps,
    )
    path = Path.from_csv(args.path, closed=args.closed) if args.path else config.default_path()
    laps = config.laps if path.closed else 1
    guess = int(path.length * laps / 0.3 / config.dt * 1.15)
    progress = None if args.quiet else _Progress(guess)
    if progress is not None:
        print(f"mssr demo: {path.name}, {laps} lap(s), source {args.source}", file=sys.stderr)
    factory = None
    if args.source == "devices":
        from mssr.sim.experiment.rig import rig_factory

        factory = rig_factory()
    result = run_experiment(config, path=path, source_factory=factory, progress=progress)
    without = None
    if args.compare_steering:
        if progress is not None:
            print("mssr demo: again, steered by odometry alone", file=sys.stderr)
        without = run_experiment(
            replace(config, steer_by="odometry"), path=path, source_factory=factory,
            progress=progress,
        )
    if args.record:
        result.recording.save(args.record)
    figures = _outputs(result, args.plot_dir) if args.plot_dir else []
    if without is not None and args.plot_dir:
        try:
            figures.append(write_trajectory_comparison(result, without, args.plot_dir))
        except ConfigurationError as exc:
            print(f"mssr: figures skipped: {exc}", file=sys.stderr)
    if args.json:
        out = result.to_json_dict()
        if without is not None:
            out["steered_by_odometry"] = without.to_json_dict()
        print(json.dumps(out))
    else:
        print(result.table())
        if without is not None:
            tr, tw = result.tracking, without.tracking
            print(
                f"Fig. 11: true trajectory off the path, RMS / max: with EKF "
                f"{tr.rmse_m:.3f} / {tr.max_m:.3f} m, without EKF {tw.rmse_m:.3f} / "
                f"{tw.max_m:.3f} m"
            )
        if args.record:
            print(f"measurements recorded to {args.record}")
        for f in figures:
            print(f"wrote {f}")
    return 0
