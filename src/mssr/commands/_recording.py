"""``--record FILE.mcap`` and ``--live [HOST:PORT]`` for the commands that run something
(``mssr run``, ``mssr demo``), and the MCAP side of ``mssr replay``.

Each command adds the options with :func:`add_arguments`, checks them before any work with
:func:`check_arguments` (one line naming the option: a directory, a missing parent, a
``.npz`` name, a bad address) and wraps its run in :func:`runtime_recording` (the runtime)
or writes the experiment with :func:`mssr.experiment.recorder.write_experiment`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, TextIO

from mssr.errors import ConfigurationError
from mssr.record.writer import (
    DEFAULT_LIVE,
    Recorder,
    check_live_port,
    live_urls,
    parse_live_address,
)

if TYPE_CHECKING:
    from mssr.record.replay import FusionSettings
    from mssr.robot.loop import Runtime

__all__ = [
    "add_arguments",
    "add_replay_arguments",
    "check_arguments",
    "check_record_path",
    "experiment_live",
    "is_mcap",
    "live_banner",
    "replay_command",
    "runtime_recording",
]


def add_arguments(p: argparse.ArgumentParser, *, live: bool = True) -> None:
    """Add ``--record FILE.mcap`` (and ``--live [HOST:PORT]``) to a command's parser."""
    p.add_argument("--record", metavar="FILE.mcap",
                   help="record every topic as ROS 2 messages in an MCAP file (rosbag2 "
                   "layout: ros2 bag play, Foxglove and rosbags read it; mssr replay "
                   "re-runs the fusion over it)")
    if live:
        p.add_argument("--live", nargs="?", const=DEFAULT_LIVE, default=None,
                       metavar="HOST:PORT",
                       help="serve the topics to Foxglove while it runs (Foxglove WebSocket, "
                       f"default {DEFAULT_LIVE}; ':PORT' or 'PORT' on 127.0.0.1, ':0' a free "
                       "port, '0.0.0.0:PORT' every interface; layout: "
                       "docs/foxglove-layout.json)")


def check_record_path(path: str, option: str = "--record") -> str:
    """Check that an MCAP recording can be written at ``path`` (before any work).

    Raises:
        ConfigurationError: naming ``option`` and ``path``: not ``.mcap``, a directory, a
            missing parent directory, no permission.
    """
    if os.path.isdir(path):
        raise ConfigurationError(f"{option} {path!r} is a directory, not a file")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ConfigurationError(f"{option} {path!r}: the directory {parent!r} does not exist")
    if not path.endswith(".mcap"):
        hint = " (the .npz format is gone; recordings are MCAP)" if path.endswith(".npz") \
            else ""
        raise ConfigurationError(f"{option} {path!r}: the name must end in .mcap{hint}")
    from mssr.commands._options import check_output_file

    return check_output_file(path, option)  # a real write: root passes os.access on /proc


def check_arguments(args: argparse.Namespace) -> None:
    """Check ``args.record`` and ``args.live`` (when present) before the run."""
    record = getattr(args, "record", None)
    if record:
        check_record_path(record)
    live = getattr(args, "live", None)
    if live is not None:
        try:
            host, port = parse_live_address(live)
        except ConfigurationError as exc:
            raise ConfigurationError(f"--live: {exc}") from None
        check_live_port(host, port)  # a taken port: now, not after the devices opened


def live_banner(live: str | None, port: int | None) -> str:
    """The line saying where to open the live view (every reachable address)."""
    host = parse_live_address(live)[0]
    urls = live_urls(host, int(port or 0))
    return f"live view: {' or '.join(urls)} (Foxglove: Open connection > Foxglove WebSocket)"


@contextlib.contextmanager
def runtime_recording(runtime: Runtime, record: str | None, live: str | None,
                      *, status: TextIO | None = None, settings: FusionSettings | None = None,
                      ) -> Iterator[Recorder | None]:
    """Record and/or serve ``runtime``'s cycles while the block runs (nothing when both
    are None); the file is finished when the block ends, however it ends (``settings``:
    the estimator's, when it is not the runtime's own, see
    :func:`mssr.record.robot.open_runtime_recorder`)."""
    if not record and live is None:
        yield None
        return
    from mssr.record.robot import open_runtime_recorder

    recorder, publisher = open_runtime_recorder(runtime, record or None, live, overwrite=True,
                                                settings=settings)
    out = sys.stderr if status is None else status
    with recorder:
        if recorder.server is not None:
            print(live_banner(live, recorder.live_port), file=out, flush=True)
        runtime.publishers.append(publisher)
        try:
            yield recorder
        finally:
            runtime.publishers.remove(publisher)
    if record:
        print(f"recorded to {record}", file=out, flush=True)


@contextlib.contextmanager
def experiment_live(live: str | None, status: TextIO | None = None
                    ) -> Iterator[Callable[[Any], Callable[..., None] | None]]:
    """``mssr demo --live``: while the block runs, a live view (None: none); yields
    ``factory(config)`` -> the progress callback publishing the steps of a run with that
    :class:`~mssr.experiment.ExperimentConfig` (None without a live view)."""
    if live is None:
        yield lambda config: None
        return
    from mssr.experiment.recorder import ExperimentLive

    with Recorder(live=live) as rec:
        if status is not None:
            print(live_banner(live, rec.live_port), file=status, flush=True)
        yield lambda config: ExperimentLive(rec, config)


def is_mcap(path: str) -> bool:
    """True when ``path`` starts with the MCAP magic (an MCAP recording, even if cut)."""
    from mssr.record.reader import MCAP_MAGIC

    try:
        with open(path, "rb") as fh:
            return fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    """``mssr replay FILE.mcap``'s options: ``--config`` and ``--record``."""
    p.add_argument("--config", metavar="FILE.toml",
                   help="replay with other fusion settings (MCAP recordings): a TOML file "
                   "with delta, r33_window, r33_floor, r33_reference, adaptive_r33, "
                   "fixed_r33, gps_variance (top level, [fusion] or a robot config's "
                   "[noise]; compass_std sets r33_floor)")
    p.add_argument("--record", metavar="FILE.mcap",
                   help="write a new recording with the replayed estimate (MCAP recordings)")


#: --config keys an experiment recording takes, and its ExperimentConfig field
_EXPERIMENT_TUNABLE = {"delta": "delta", "r33_window": "r33_window",
                       "r33_reference": "r33_reference", "gps_variance": "gps_variance",
                       "compass_std": "compass_sigma"}


def _experiment_config(config: Any, overrides: dict[str, Any]) -> Any:
    """An experiment's settings with ``--config`` overrides (the keys it has)."""
    bad = sorted(set(overrides) - set(_EXPERIMENT_TUNABLE))
    if bad:
        raise ConfigurationError(
            f"--config: {', '.join(bad)} cannot change for a demo recording (its fusion "
            f"always adapts r33; give {', '.join(_EXPERIMENT_TUNABLE)})")
    kw = {_EXPERIMENT_TUNABLE[k]: v for k, v in overrides.items()}
    if kw.get("gps_variance") == 0:
        kw["gps_variance"] = None  # 0: do not fuse, as the runtime's setting
    try:
        return dataclasses.replace(config, **kw)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"--config: {exc}") from None


def _same_file(a: str, b: str) -> bool:
    """True when paths ``a`` and ``b`` name one file (through links too)."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return os.path.abspath(a) == os.path.abspath(b)


def _say_if_cut(path: str) -> None:
    """One line on stderr when ``path`` was cut short or has damaged chunks: the replay
    covers what it holds, up to its last complete chunk."""
    from mssr.record.reader import RecordingFile

    info = RecordingFile(path).info()
    if not info.complete:
        print(f"mssr replay: {path} is incomplete ({info.problem}): replaying its "
              f"{info.duration_s:.1f} s of intact messages; '{info.recover_command}' writes a "
              "complete copy", file=sys.stderr, flush=True)


def replay_command(args: argparse.Namespace) -> int:
    """``mssr replay FILE.mcap [--config FILE.toml] [--record OUT.mcap] [--json]
    [--plot-dir DIR]``.

    A demo recording (``mssr/experiment`` metadata) is scored again from its exact
    measurements: the same table (or JSON) as the run, digit for digit (other settings with
    ``--config``); a runtime recording is replayed from its topics
    (:func:`mssr.record.replay.replay_recording`). Either way the text ends with the largest
    difference between the replayed and the recorded ``/odometry/filtered``.
    """
    from mssr.experiment.recorder import read_experiment, write_experiment
    from mssr.record.replay import load_overrides, replay_recording

    record = getattr(args, "record", None) or None
    plot_dir = getattr(args, "plot_dir", None) or None
    as_json = bool(getattr(args, "json", False))
    if record:
        check_record_path(record)
        if _same_file(record, args.file):
            raise ConfigurationError(f"--record {record!r} is the recording replayed")
    if plot_dir:
        from mssr.commands._options import check_output_dir

        check_output_dir(plot_dir, "--plot-dir")
    overrides: dict[str, Any] = {}
    if getattr(args, "config", None):
        overrides = load_overrides(args.config)
    _say_if_cut(args.file)
    found = read_experiment(args.file)
    if found is not None:
        from mssr.experiment import replay as score

        rec = found.recording
        if overrides:
            rec = dataclasses.replace(rec, config=_experiment_config(rec.config, overrides))
        result = score(rec)
        if record:
            write_experiment(rec, record, time_offset_ns=found.time_offset_ns,
                             overwrite=True)
        check = None if overrides else replay_recording(args.file)
        figures: list[str] = []
        if plot_dir:
            from mssr.commands.demo import write_outputs

            figures = write_outputs(result, plot_dir)
        if as_json:
            print(json.dumps(result.to_json_dict()))
            return 0
        print(result.table())
        if check is not None:
            print(check.text().splitlines()[-1])
    else:
        if plot_dir:
            raise ConfigurationError("--plot-dir: figures are drawn for demo recordings only "
                                     f"({args.file!r} was recorded by another producer)")
        res = replay_recording(args.file, overrides=overrides or None, record=record,
                               overwrite=True)
        figures = []
        if as_json:
            print(json.dumps({
                "cycles": len(res.replayed), "producer": res.settings.producer,
                "max_position_diff_m": res.max_position_diff,
                "max_heading_diff_rad": res.max_heading_diff,
                "final_pose": list(res.replayed[-1]) if len(res.replayed) else None,
                "settings": json.loads(res.settings.to_json()),
                "recorded_to": record,
            }))
            return 0
        print(res.text())
    if record:
        print(f"recorded to {record}")
    for f in figures:
        print(f"wrote {f}")
    return 0
