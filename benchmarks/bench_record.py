"""Recording benchmark: ROS 2 serialization, and the recorder against the robot's full rate.

Measured in one run, each beside its baseline:

* ``serialize LaserScan``: a 361-range scan (the LMS at 75 scans/s) to CDR bytes with
  mssr's fixed-layout packer (:func:`mssr.record.convert.laser_scan`) beside rosbags' plain
  serializer (build the rosbags message, ``serialize_cdr``); the bytes are identical.
* ``serialize PointCloud2``: one finished 3D sweep (181 scans of 361 points) the same two
  ways; also ``Odometry`` (with covariance), ``Range`` and the 8 sonar cones
  (``MarkerArray``), each written several times per cycle.
* ``record robot seconds``: one second of the robot's traffic (75 scans; 10 Hz joint
  states, compass, 8 sonars, GPS fix, /odom, /odometry/filtered, /tf, /cmd_vel; 1 Hz
  diagnostics; 5 Hz 640x480 omni images as JPEG) written through
  :class:`mssr.record.Recorder` to an MCAP file (zstd chunks), over and over: messages/s,
  MB/s of CDR written and robot seconds per wall second ("x robot rate", target >= 10):
  with mssr's fixed-layout packers, with rosbags' serializer for every type (the packers
  swapped out for the run), and without images.
* ``runtime`` (``--runtime S``): ``mssr run --sim`` cycles for S s with recording off,
  on, off, on (same process): cycle latency and the loop's CPU cost per cycle (which
  includes the publishers), p50/p99, and their ratios on/off (target: within 10 %).

Run: ``python benchmarks/bench_record.py [--json] [--repeat N] [--quick] [--runtime S]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from mssr.messages import (
    CovarianceType,
    Header,
    Heading,
    Image,
    LaserScan,
    NavSatFix,
    NavSatStatus,
    PointCloud,
    RadiationType,
    Range,
    SonarSweep,
)
from mssr.record import convert
from mssr.record.writer import Recorder

T0 = 1_797_000_000_000_000_000


def _scan(stamp: int = 0, seed: int = 1) -> LaserScan:
    rng = np.random.default_rng(seed)
    return LaserScan(Header(stamp, "laser"), -math.pi / 2, math.pi / 2, math.pi / 360, 0.0,
                     1 / 75, 0.0, 81.91, rng.uniform(0.2, 30.0, 361))


def _best(fn: Callable[[], int], repeat: int) -> tuple[float, int]:
    best, n = math.inf, 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        best = min(best, time.perf_counter() - t0)
    return best, n


class _Health:
    def __init__(self, name: str) -> None:
        self.name = self.kind = name
        self.state, self.rate_hz, self.messages, self.errors = "ok", 10.0, 100, 0
        self.reopens, self.last_error = 0, None


_SCANS = [_scan(seed=k) for k in range(75)]  # different ranges: zstd gets real work


def _robot_second(rec: Recorder, second: int, scans: Callable[[LaserScan, int], bytes],
                  images: bool, frames: Sequence[Image]) -> None:
    """Write one second of the robot's traffic (see the module docstring)."""
    base = second * 1_000_000_000
    for k in range(75):
        t = base + k * 13_333_333
        rec.write("/scan", "sensor_msgs/msg/LaserScan", scans(_SCANS[k], t + T0), t + T0)
    joints = ("right_wheel_joint", "left_wheel_joint")
    for k in range(10):
        t = base + k * 100_000_000
        h = Header(t, "base_link")
        rec.joint_states(t, joints, (k * 0.1, k * 0.11), (1.0, 1.1))
        rec.compass(Heading(Header(t, "compass"), 0.1 * k, 1e-4))
        rec.sonar(SonarSweep(h, tuple(Range(Header(t, f"sonar_{i}"), RadiationType.ULTRASOUND,
                                             0.5, 0.04, 4.0, 1.0 + i) for i in range(8)),
                             k, False))
        rec.fix(NavSatFix(Header(t, "gps"), NavSatStatus.STATUS_FIX, 48.1, 11.5, 520.0,
                          np.eye(3), CovarianceType.COVARIANCE_TYPE_APPROXIMATED))
        pose = (0.1 * k, 0.0, 0.01 * k)
        rec.odometry("/odom", t, pose, v=0.2, omega=0.1)
        rec.odometry("/odometry/filtered", t, pose, covariance=np.eye(3) * 1e-3, v=0.2,
                     omega=0.1)
        rec.tf(t, [("odom", "base_link", pose[0], pose[1], 0.0, pose[2])])
        rec.cmd_vel(t, 0.2, 0.1)
    rec.diagnostics(base, {n: _Health(n) for n in ("board", "gps", "lms")})  # type: ignore[misc]
    if images:
        for k in range(5):
            t = base + k * 200_000_000
            rec.image(Image(Header(t, "omni"), frames[k].data))


_PACKED = ("laser_scan", "point_cloud", "odometry", "range_msg", "sonar_cones")


@contextlib.contextmanager
def _rosbags_everywhere() -> Iterator[None]:
    """Every fixed-layout packer of mssr.record.convert replaced by its rosbags twin."""
    saved = {name: getattr(convert, name) for name in _PACKED}
    try:
        for name in _PACKED:
            setattr(convert, name, getattr(convert, f"{name}_rosbags"))
        yield
    finally:
        for name, fn in saved.items():
            setattr(convert, name, fn)


def _record_case(seconds: int, scans: Callable[[LaserScan, int], bytes], images: bool,
                 repeat: int) -> dict[str, Any]:
    # a camera-like image: smooth shading, some texture and noise (pure noise is JPEG's worst)
    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:480, 0:640]
    frames = []
    for k in range(5):
        base = 128 + 60 * np.sin(xx / 40.0 + k) * np.cos(yy / 30.0) + rng.normal(0, 6, xx.shape)
        pix = np.clip(np.stack([base, base * 0.8 + 20, 255 - base], axis=2), 0, 255)
        frames.append(Image(Header(0, "omni"), pix.astype(np.uint8)))
    best = math.inf
    msgs = nbytes = size = 0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "bench.mcap")
            t0 = time.perf_counter()
            with Recorder(path, time_offset_ns=T0, image_rate_hz=0.0) as rec:
                for s in range(seconds):
                    _robot_second(rec, s, scans, images, frames)
                stats = rec.stats()
            dt = time.perf_counter() - t0
            size = os.path.getsize(path)
        if dt < best:
            best = dt
            msgs = sum(s.messages for s in stats.values())
            nbytes = sum(s.bytes for s in stats.values())
    return {"robot_seconds": seconds, "seconds": best, "messages": msgs,
            "messages_per_s": msgs / best, "mb_per_s": nbytes / best / 1e6,
            "file_mb": size / 1e6, "x_robot_rate": seconds / best}


def _runtime_case(duration: float) -> dict[str, Any]:
    from mssr.control import ScriptedCommands
    from mssr.record.robot import open_runtime_recorder
    from mssr.robot.config import paper_config
    from mssr.robot.loop import Runtime

    cfg = paper_config().all_simulated()
    out: dict[str, list[dict[str, float]]] = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as d:
        for i, mode in enumerate(("off", "on", "off", "on")):
            with Runtime(cfg, commands=ScriptedCommands([(duration, 0.2, 0.1)])) as rt:
                if mode == "on":
                    rec, pub = open_runtime_recorder(rt, os.path.join(d, f"{i}.mcap"), None)
                    rt.publishers.append(pub)
                    with rec:
                        s = rt.run(duration)
                else:
                    s = rt.run(duration)
            out[mode].append({"latency_p50_ms": s.latency_ms["p50"],
                              "latency_p99_ms": s.latency_ms["p99"],
                              "cost_p50_ms": s.host_cost_ms["p50"],
                              "cost_p99_ms": s.host_cost_ms["p99"], "cycles": s.cycles})

    def med(mode: str, key: str) -> float:
        return float(np.median([r[key] for r in out[mode]]))

    keys = ("latency_p50_ms", "latency_p99_ms", "cost_p50_ms", "cost_p99_ms")
    return {"duration_s": duration, "runs": out,
            "off": {k: med("off", k) for k in keys}, "on": {k: med("on", k) for k in keys},
            "ratio_on_off": {k: med("on", k) / med("off", k) if med("off", k) else math.nan
                             for k in keys}}


def _images_case(duration: float) -> dict[str, Any]:
    """``mssr run --sim`` with the simulated omni camera (10 frames/s), recording on, with
    its JPEG images at 5 Hz and without (``image_rate_hz = 0``): off/on/off/on, medians."""
    import dataclasses

    from mssr.control import ScriptedCommands
    from mssr.record.reader import RecordingFile
    from mssr.record.robot import open_runtime_recorder
    from mssr.robot.config import paper_config, parse_config
    from mssr.robot.loop import Runtime

    base = paper_config().all_simulated()
    cfgs = {}
    for mode, rate in (("off", 0.0), ("on", 5.0)):
        omni = parse_config('[devices.omni]\nkind = "omni"\nport = "sim"\nrate_hz = 10.0\n'
                            f"image_rate_hz = {rate}\n").devices
        cfgs[mode] = dataclasses.replace(base, devices=(*base.devices, *omni))
    out: dict[str, list[dict[str, float]]] = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as d:
        for i, mode in enumerate(("off", "on", "off", "on")):
            path = os.path.join(d, f"{i}.mcap")
            with Runtime(cfgs[mode], commands=ScriptedCommands([(duration, 0.2, 0.1)])) as rt:
                rec, pub = open_runtime_recorder(rt, path, None)
                rt.publishers.append(pub)
                with rec:
                    s = rt.run(duration)
            info = RecordingFile(path).info()
            img = info.topic("/omni/image/compressed")
            n = img.count if img is not None else 0
            size = sum(len(m.msg.data) for m in RecordingFile(path).messages(
                ["/omni/image/compressed"])) if n else 0
            out[mode].append({"latency_p50_ms": s.latency_ms["p50"],
                              "latency_p99_ms": s.latency_ms["p99"],
                              "cost_p50_ms": s.host_cost_ms["p50"],
                              "cost_p99_ms": s.host_cost_ms["p99"], "cycles": s.cycles,
                              "images_per_s": n / duration,
                              "image_kb": size / n / 1e3 if n else 0.0})

    def med(mode: str, key: str) -> float:
        return float(np.median([r[key] for r in out[mode]]))

    keys = ("latency_p50_ms", "latency_p99_ms", "cost_p50_ms", "cost_p99_ms")
    return {"duration_s": duration, "runs": out,
            "off": {k: med("off", k) for k in keys}, "on": {k: med("on", k) for k in keys},
            "ratio_on_off": {k: med("on", k) / med("off", k) if med("off", k) else math.nan
                             for k in keys},
            "images_per_s": med("on", "images_per_s"), "image_kb": med("on", "image_kb")}


def run(repeat: int = 5, quick: bool = False, runtime: float = 0.0,
        images: float = 0.0) -> dict[str, Any]:
    """Every case; returns the JSON-able result."""
    scan = _scan()
    n = 2000 if quick else 20000
    for name in _PACKED:  # the packers write rosbags' bytes
        assert getattr(convert, name) is not getattr(convert, f"{name}_rosbags")
    stamp = T0 + 123

    def packer() -> int:
        f = convert.laser_scan
        for _ in range(n):
            f(scan, stamp)
        return n

    def rosbags_scan() -> int:
        f = convert.laser_scan_rosbags
        for _ in range(n):
            f(scan, stamp)
        return n

    assert convert.laser_scan(scan, stamp) == convert.laser_scan_rosbags(scan, stamp)
    pts = np.random.default_rng(3).normal(size=(181 * 361, 3))
    cloud = PointCloud(Header(0, "laser"), pts)
    m = 50 if quick else 300

    def cloud_packer() -> int:
        for _ in range(m):
            convert.point_cloud(cloud, stamp)
        return m

    def cloud_rosbags() -> int:
        for _ in range(m):
            convert.point_cloud_rosbags(cloud, stamp)
        return m

    cov = np.diag([1e-3, 2e-3, 3e-4])

    def odo(fn: Callable[..., bytes]) -> Callable[[], int]:
        def go() -> int:
            for _ in range(n):
                fn(stamp, (1.0, 2.0, 0.3), covariance=cov, v=0.2, omega=0.1)
            return n
        return go

    sonars = [Range(Header(0, f"sonar_{i}"), RadiationType.ULTRASOUND, 0.5, 0.04, 4.0,
                    1.0 + 0.3 * i) for i in range(8)]

    def each(fn: Callable[[Any, int], bytes], arg: Any, count: int) -> Callable[[], int]:
        def go() -> int:
            for _ in range(count):
                fn(arg, stamp)
            return count
        return go

    rows: list[dict[str, Any]] = []
    for label, base_fn, fn, unit in (
        ("serialize LaserScan (361 ranges)", rosbags_scan, packer, "scans"),
        ("serialize PointCloud2 (65 341 points)", cloud_rosbags, cloud_packer, "clouds"),
        ("serialize Odometry (+ covariance)", odo(convert.odometry_rosbags),
         odo(convert.odometry), "messages"),
        ("serialize Range", each(convert.range_msg_rosbags, sonars[0], n),
         each(convert.range_msg, sonars[0], n), "messages"),
        ("serialize 8 sonar cones (MarkerArray)", each(convert.sonar_cones_rosbags, sonars,
                                                       n // 20),
         each(convert.sonar_cones, sonars, n // 20), "arrays"),
    ):
        base_fn()
        fn()  # warm up
        tb, count = _best(base_fn, repeat)
        tf, _ = _best(fn, repeat)
        rows.append({"case": label, "unit": unit, "count": count,
                     "rosbags_per_s": count / tb, "mssr_per_s": count / tf, "ratio": tb / tf})
    seconds = 3 if quick else 10
    _record_case(1, convert.laser_scan, True, 1)  # warm up: the writer, OpenCV's JPEG
    rec_rows = {"mssr packers, with images": _record_case(seconds, convert.laser_scan, True,
                                                         repeat)}
    with _rosbags_everywhere():
        rec_rows["rosbags serializer, with images"] = _record_case(
            seconds, convert.laser_scan_rosbags, True, repeat)
    rec_rows["mssr packers, no images"] = _record_case(seconds, convert.laser_scan, False,
                                                       repeat)
    result: dict[str, Any] = {
        "benchmark": "record", "python": platform.python_version(), "repeat": repeat,
        "serialize": rows, "record": rec_rows,
    }
    if runtime > 0:
        result["runtime"] = _runtime_case(runtime)
    if images > 0:
        result["images"] = _images_case(images)
    return result


def _table(r: dict[str, Any]) -> str:
    lines = [f"best of {r['repeat']} runs; ratio = rosbags time / mssr time (higher is faster)",
             f"{'case':40s} {'rosbags/s':>12s} {'mssr/s':>12s} {'ratio':>7s}"]
    for row in r["serialize"]:
        lines.append(f"{row['case']:40s} {row['rosbags_per_s']:12.0f} {row['mssr_per_s']:12.0f} "
                     f"{row['ratio']:7.2f}")
    lines += ["", "recorder, one robot second = 75 scans + 10 Hz topics + 1 Hz diagnostics "
              "+ 5 images (640x480 JPEG)",
              f"{'case':34s} {'msgs/s':>9s} {'MB/s':>7s} {'file MB':>8s} {'x robot rate':>13s}"]
    for name, row in r["record"].items():
        lines.append(f"{name:34s} {row['messages_per_s']:9.0f} {row['mb_per_s']:7.1f} "
                     f"{row['file_mb']:8.2f} {row['x_robot_rate']:13.1f}")
    if "runtime" in r:
        rt = r["runtime"]
        lines += ["", f"runtime, {rt['duration_s']:g} s per run, off/on/off/on (medians, ms)",
                  f"{'':8s} {'lat p50':>8s} {'lat p99':>8s} {'cpu p50':>8s} {'cpu p99':>8s}"]
        for mode in ("off", "on", "ratio_on_off"):
            v = rt[mode]
            lines.append(f"{mode:8s} {v['latency_p50_ms']:8.3f} {v['latency_p99_ms']:8.3f} "
                         f"{v['cost_p50_ms']:8.3f} {v['cost_p99_ms']:8.3f}")
    if "images" in r:
        im = r["images"]
        lines += ["", f"runtime with the omni camera, {im['duration_s']:g} s per run, recording "
                  "on, images off/on/off/on (medians, ms)",
                  f"{'':8s} {'lat p50':>8s} {'lat p99':>8s} {'cpu p50':>8s} {'cpu p99':>8s}"]
        for mode in ("off", "on", "ratio_on_off"):
            v = im[mode]
            lines.append(f"{mode:8s} {v['latency_p50_ms']:8.3f} {v['latency_p99_ms']:8.3f} "
                         f"{v['cost_p50_ms']:8.3f} {v['cost_p99_ms']:8.3f}")
        lines.append(f"images written: {im['images_per_s']:.2f}/s, {im['image_kb']:.1f} kB each")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a table (or JSON with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--repeat", type=int, default=5, help="rounds per measurement")
    parser.add_argument("--quick", action="store_true", help="fewer iterations (a smoke run)")
    parser.add_argument("--runtime", type=float, default=0.0, metavar="S",
                        help="also time mssr run --sim cycles for S s with recording off/on")
    parser.add_argument("--images", type=float, default=0.0, metavar="S",
                        help="also time mssr run --sim with the omni camera for S s, recording "
                             "on, its images off/on")
    args = parser.parse_args(argv)
    result = run(repeat=max(1, args.repeat), quick=args.quick, runtime=args.runtime,
                 images=args.images)
    print(json.dumps(result, indent=2) if args.json else _table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
