"""``mssr demo``: the paper's localisation experiment (Section IV), odometry alone vs the EKF.

The robot follows a rounded rectangle (or the curve of ``--path FILE.csv``) at the paper's
speeds; the results table compares odometry alone with the EKF fusing the compass (adaptive
r33). ``--plot-dir`` writes the paper's figures and the laser map, ``--record`` the
measurements for ``mssr replay``, ``--json`` prints one JSON object with keys ``odometry``
and ``ekf``.

``--source devices`` (the default) runs :class:`mssr.robot.Runtime` (the runtime a real
robot runs) on the simulated clock: the simulated MSSR boards, LMS 221 and GPS on virtual
serial pairs, read through the real drivers, with the experiment's filter and room
(:func:`mssr.experiment.devices.run_on_devices`); ``--source inprocess`` simulates the
sensors directly (:class:`mssr.experiment.InProcessSource`).

``--record`` and ``--live`` of the devices run go through the runtime's publisher, as ``mssr
run``'s do (the same topics and frames, and ``/ground_truth``), with the experiment's exact
measurement table added at the end for ``mssr replay``. Ctrl-C (SIGINT) or SIGTERM stops
the run at the next cycle: what was recorded is kept and the file finished (exit status
130 after SIGINT, 0 after SIGTERM).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import TYPE_CHECKING, Any, TextIO

from mssr.commands._options import add_command, check_output_dir
from mssr.control import PAPER_CRUISE_SPEED, Path, Reading
from mssr.errors import ConfigurationError, MssrError
from mssr.experiment import (
    ExperimentConfig,
    ExperimentResult,
    run_experiment,
    write_figures,
    write_laser_map,
    write_trajectory_comparison,
)
from mssr.experiment.recorder import chain
from mssr.fusion.pipeline import FusionStep

if TYPE_CHECKING:
    from mssr.record.replay import FusionSettings
    from mssr.record.writer import Recorder
    from mssr.robot.loop import Runtime

SOURCES = ("devices", "inprocess")


def register(sub: Any) -> None:
    """Add the ``demo`` subcommand."""
    p = add_command(sub, "demo")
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
    from mssr.commands._recording import add_arguments

    add_arguments(p)  # --record FILE.mcap (for mssr replay), --live [HOST:PORT]
    p.add_argument(
        "--source",
        choices=SOURCES,
        default=SOURCES[0],
        help="devices: the robot runtime (mssr run's loop) on the simulated clock, real "
        "drivers talking to device simulators on virtual serial pairs (default); "
        "inprocess: sensors simulated directly",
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


class Progress:
    """The demo's progress on a stream (stderr): a bar on a terminal, lines otherwise.

    On a terminal (``stream.isatty()``) one line is redrawn in place, at most every
    ``redraw_s`` seconds: a bar, the step count of the expected total, the simulated time
    and the expected remaining wall time (from the time per step so far). Elsewhere (a
    file, a pipe, a CI log) a plain line is printed about every 10 % of the expected steps.
    The total is an estimate (the path's length at the cruise speed, +15 %): the bar holds
    at 99 % until :meth:`close`.

    Args:
        total_steps: the expected number of steps (> 0).
        stream: where to write (default ``sys.stderr``).
        clock: wall-clock time source, s (default ``time.monotonic``).
        redraw_s: least time between two redraws of the bar, s.
    """

    WIDTH = 28

    def __init__(
        self,
        total_steps: int,
        *,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
        redraw_s: float = 0.1,
    ) -> None:
        self.total = max(1, int(total_steps))
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = max(1, self.total // 10)
        self._clock = clock
        self._t0 = clock()
        self._last_draw = -math.inf
        self._redraw_s = float(redraw_s)
        self._k = 0
        self._sim_t = 0.0
        self._drawn = False

    def remaining_s(self, k: int) -> float:
        """Expected wall time to the end, s, after ``k`` of :attr:`total` steps (NaN at 0)."""
        if k <= 0:
            return math.nan
        per_step = (self._clock() - self._t0) / k
        return max(0, self.total - k) * per_step

    def bar(self, k: int) -> str:
        """The bar line after ``k`` steps."""
        frac = min(k / self.total, 0.99)
        filled = int(frac * self.WIDTH)
        eta = self.remaining_s(k)
        eta_text = "--" if math.isnan(eta) else f"{eta:4.0f} s"
        return (
            f"  [{'#' * filled}{'.' * (self.WIDTH - filled)}] {frac * 100:3.0f} %  "
            f"step {k}/~{self.total}  t={self._sim_t:6.1f} s simulated  ETA {eta_text}"
        )

    def __call__(self, k: int, r: Reading, st: FusionStep) -> None:
        self._k = k
        self._sim_t = r.t
        if self.tty:
            now = self._clock()
            if now - self._last_draw >= self._redraw_s:
                self._last_draw = now
                self.stream.write("\r" + self.bar(k))
                self.stream.flush()
                self._drawn = True
        elif k % self.every == 0:
            x, y, th = st.ekf
            eta = self.remaining_s(k)
            print(
                f"  t={r.t:7.1f} s of ~{r.t / k * self.total:.0f} s"
                f"  EKF pose ({x:6.2f} m, {y:6.2f} m, {th:+.3f} rad)  r33={st.r33:.2e}"
                f"  ETA {eta:.0f} s",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        """End the bar (at 100 %, with the wall time taken) and its line."""
        if self.tty and self._drawn:
            spent = self._clock() - self._t0
            self.stream.write(
                f"\r  [{'#' * self.WIDTH}] 100 %  {self._k} steps  t={self._sim_t:6.1f} s "
                f"simulated  in {spent:.0f} s\n"
            )
            self.stream.flush()


def write_outputs(result: ExperimentResult, directory: str) -> list[str]:
    """The occupancy map (always) and the figures (when matplotlib is installed)."""
    written = write_laser_map(result, directory)
    try:
        written += write_figures(result, directory)
    except ConfigurationError as exc:  # matplotlib missing: the map and tables still stand
        print(f"mssr: figures skipped: {exc}", file=sys.stderr)
    return written


@contextlib.contextmanager
def _recorded(rt: Runtime, settings: FusionSettings, record: str | None, live: str | None,
              got: dict[str, str]) -> Iterator[Recorder | None]:
    """The devices run's context: ``--record`` / ``--live`` through the runtime's publisher
    (:func:`mssr.commands._recording.runtime_recording`), and SIGINT / SIGTERM stopping the
    run at the next cycle (the signal's name lands in ``got``)."""
    from mssr.commands._options import stop_on_signals
    from mssr.commands._recording import runtime_recording

    with runtime_recording(rt, record, live, status=sys.stderr, settings=settings) as rec, \
            stop_on_signals(rt.request_stop) as seen:
        try:
            yield rec
        finally:
            got.update(seen)


def _interrupted(result: ExperimentResult | None, signal_name: str, record: str | None
                 ) -> int:
    """Say that a signal stopped the run (and what was kept); 130 after SIGINT, else 0
    (``result`` None: stopped before its first step)."""
    rec = None if result is None else result.recording
    if rec is None:
        when, cycles = "before its first step", 0
    else:
        when, cycles = f"after {float(rec.t[-1]):.1f} s simulated", len(rec)
    kept = f"; kept and finished {record} ({cycles} cycles)" if record else ""
    print(f"mssr demo: stopped by {signal_name} {when}{kept}", file=sys.stderr, flush=True)
    return 130 if signal_name == "SIGINT" else 0


def run(args: argparse.Namespace) -> int:
    """Run the experiment and print the table (or JSON); returns 0.

    The output paths (``--plot-dir``, ``--record``) and the path file are checked before
    the run, so a bad one costs no simulation.
    """
    if args.plot_dir:
        check_output_dir(args.plot_dir, "--plot-dir")
    from mssr.commands._recording import check_arguments, experiment_live

    check_arguments(args)  # --record FILE.mcap / --live, before the run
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
    guess = int(path.length * laps / PAPER_CRUISE_SPEED / config.dt * 1.15)
    if not args.quiet:
        print(f"mssr demo: {path.name}, {laps} lap(s), source {args.source}", file=sys.stderr)
    devices = args.source == "devices"
    got: dict[str, str] = {}  # the signal that stopped the run, if one did

    def run_once(cfg: ExperimentConfig, *, recorded: bool) -> ExperimentResult:
        progress = None if args.quiet else Progress(guess)
        try:
            if devices:  # mssr.robot.Runtime on simulated devices, its publisher recording
                from mssr.experiment.devices import run_on_devices

                def recording(rt: Runtime, settings: FusionSettings
                              ) -> contextlib.AbstractContextManager[Recorder | None]:
                    return _recorded(rt, settings, args.record if recorded else None,
                                     args.live if recorded else None, got)

                return run_on_devices(cfg, path=path, progress=progress, recording=recording)
            steps = chain(progress, live(cfg))  # the bar, and --live's publisher
            return run_experiment(cfg, path=path, progress=steps)
        finally:
            if progress is not None:
                progress.close()

    with experiment_live(None if devices else args.live,
                         None if args.quiet else sys.stderr) as live:
        try:
            result = run_once(config, recorded=True)
        except MssrError:
            if got:  # stopped before its first step
                return _interrupted(None, got["signal"], args.record)
            raise
        if got:
            return _interrupted(result, got["signal"], args.record)
        without = None
        if args.compare_steering:
            if not args.quiet:
                print("mssr demo: again, steered by odometry alone", file=sys.stderr)
            # (--record and --live carry the first run)
            try:
                without = run_once(replace(config, steer_by="odometry"), recorded=False)
            except MssrError:
                if got:
                    return _interrupted(None, got["signal"], None)
                raise
            if got:
                return _interrupted(without, got["signal"], None)
    if args.record and not devices:
        from mssr.experiment.recorder import write_experiment

        write_experiment(result.recording, args.record, overwrite=True)
    figures = write_outputs(result, args.plot_dir) if args.plot_dir else []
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
