"""``mssr map``: occupancy maps in the map_server format (YAML + PGM).

* ``mssr map plan MAP.yaml X1,Y1 X2,Y2 [--radius R] [--json]``: the global planner's path
  between two world points (m; the map's origin and resolution applied). ``--json`` prints
  ``{"length_m": L, "points": [[x, y], ...]}`` from the start point to the goal point
  exactly; no path: exit status 1 and the reason. A point with a negative X looks like an
  option to the argument parser: put ``--`` before the points (``-- -2,1 3,1``).
* ``mssr map save REC.mcap OUT.yaml [--resolution R]``: the last ``/map`` of a recording
  (with ``--resolution``: rebuilt from its scans at R m cells), or
  (when it has none) a map rebuilt from its ``/scan`` messages placed with
  ``/odometry/filtered`` and the laser's mount from ``/tf_static``.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from mssr.commands._options import add_command, check_input_file, check_output_file
from mssr.errors import ConfigurationError, MssrError


def _point(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y in metres, got {text!r}")
    return x, y


def register(sub: Any) -> None:
    """Add the ``map`` subcommand and its actions."""
    p = add_command(sub, "map", description=__doc__)
    acts = p.add_subparsers(dest="map_command", required=True, metavar="ACTION")
    plan = acts.add_parser("plan", help="plan a path on a saved map")
    plan.add_argument("map", help="the map's YAML file (map_server format)")
    plan.add_argument("start", type=_point, help="start X,Y in the map frame, m (a negative X: "
                      "put -- before the points, mssr map plan MAP.yaml -- -2,1 3,1)")
    plan.add_argument("goal", type=_point, help="goal X,Y in the map frame, m")
    plan.add_argument("--radius", type=float, default=0.0,
                      help="robot radius the obstacles are inflated by, m (default 0)")
    plan.add_argument("--unknown-occupied", action="store_true",
                      help="treat unknown cells as occupied (default: plan through them)")
    plan.add_argument("--json", action="store_true", help="print the path as JSON")
    plan.set_defaults(func=run_plan)
    save = acts.add_parser("save", help="save the map of a recording")
    save.add_argument("recording", help="an MCAP recording (mssr run --record)")
    save.add_argument("out", help="the map's YAML file to write (the PGM goes beside it)")
    save.add_argument("--resolution", type=float, default=None,
                      help="rebuild the map from the recording's scans at this cell size, m "
                           "(even when it has a /map; default: its last /map, else rebuilt "
                           "at 0.05)")
    save.set_defaults(func=run_save)


def run_plan(args: argparse.Namespace) -> int:
    """Plan and print; returns 0 (no path: MssrError, exit 1)."""
    from mssr.control.planner import plan_path
    from mssr.perception.mapfile import load_map

    if not (math.isfinite(args.radius) and args.radius >= 0):
        raise ConfigurationError(f"--radius must be a finite number >= 0 m, got {args.radius!r}")
    grid = load_map(check_input_file(args.map, "map"))
    res = plan_path(grid, args.start, args.goal, radius=args.radius,
                    unknown_is_free=not args.unknown_occupied)
    if not res.ok:
        raise MssrError(f"no path: {res.reason}")
    if args.json:
        print(json.dumps(res.as_dict()))
    else:
        print(f"path {res.length_m:.3f} m, {len(res.points)} points (x m, y m):")
        for x, y in res.points:
            print(f"{x:.4f} {y:.4f}")
    return 0


def _grid_from_msg(msg: Any) -> Any:
    import numpy as np

    from mssr.perception.grid import GridMap

    info = msg.info
    q = info.origin.orientation
    if abs(q.z) > 1e-9 or abs(q.x) > 1e-9 or abs(q.y) > 1e-9:
        raise ConfigurationError("the recording's /map has a rotated origin; only yaw 0 is "
                                 "supported")
    data = np.asarray(msg.data, dtype=np.int8).reshape(int(info.height), int(info.width))
    # the message's resolution is a float32: 0.05 arrives as 0.05000000074505806; take the
    # shortest decimal that is the same float32 (0.05), as the map's author wrote it
    resolution = float(str(np.float32(info.resolution)))
    return GridMap(data, resolution,
                   (float(info.origin.position.x), float(info.origin.position.y)), "map")


def _rebuild(rec: Any, path: str, resolution: float) -> Any:
    import numpy as np

    from mssr.messages import Header, LaserScan
    from mssr.perception.grid import OccupancyGridMap
    from mssr.perception.scan import scan_points
    from mssr.record.convert import quaternion_yaw

    mounts: dict[str, tuple[float, float, float]] = {}
    pose: tuple[float, float, float] | None = None
    placed = []
    for m in rec.messages(["/tf_static", "/odometry/filtered", "/scan"]):
        if m.topic == "/tf_static":
            for t in m.msg.transforms:
                tr, q = t.transform.translation, t.transform.rotation
                mounts[t.child_frame_id] = (float(tr.x), float(tr.y),
                                            quaternion_yaw(q.x, q.y, q.z, q.w))
        elif m.topic == "/odometry/filtered":
            p, q = m.msg.pose.pose.position, m.msg.pose.pose.orientation
            pose = (float(p.x), float(p.y), quaternion_yaw(q.x, q.y, q.z, q.w))
        elif pose is not None:
            s = m.msg
            scan = LaserScan(Header(0, s.header.frame_id), s.angle_min, s.angle_max,
                             s.angle_increment, s.time_increment, s.scan_time, s.range_min,
                             s.range_max, np.asarray(s.ranges, dtype=np.float32))
            mx, my, myaw = mounts.get(s.header.frame_id, (0.0, 0.0, 0.0))

            class _M:
                x, y, yaw = mx, my, myaw

            sp = scan_points(scan, _M(), pose)
            if sp.world is not None and sp.world_origin is not None:
                placed.append((sp, sp.world, sp.world_origin))
    if not placed:
        raise MssrError(f"{path!r} has no /map and no /scan with /odometry/filtered before it "
                        "to rebuild one from")
    pts = np.concatenate([np.vstack([w, [o]]) for _, w, o in placed])
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    grid = OccupancyGridMap(float(hi[0] - lo[0]), float(hi[1] - lo[1]), resolution,
                            (float(lo[0]), float(lo[1])))
    for sp, _, _ in placed:
        grid.add_scan(sp)
    return grid.snapshot()


def run_save(args: argparse.Namespace) -> int:
    """Write the recording's map; returns 0."""
    from mssr.perception.mapfile import save_map
    from mssr.record.reader import RecordingFile

    if args.resolution is not None and not (math.isfinite(args.resolution)
                                            and args.resolution > 0):
        raise ConfigurationError(
            f"--resolution must be a finite number > 0 m, got {args.resolution!r}")
    if not args.out.lower().endswith((".yaml", ".yml")):
        raise ConfigurationError(f"OUT {args.out!r} must end in .yaml or .yml")
    check_output_file(args.out, "OUT")
    rec = RecordingFile(check_input_file(args.recording, "recording"))
    last = None
    if args.resolution is None:  # (--resolution asks for a rebuild from the scans)
        for m in rec.messages(["/map"]):
            last = m.msg
    if last is not None:
        grid, how = _grid_from_msg(last), "the last /map"
    else:
        resolution = 0.05 if args.resolution is None else args.resolution
        grid, how = _rebuild(rec, args.recording, resolution), "rebuilt from /scan"
    ypath, pgm = save_map(args.out, grid)
    print(f"wrote {ypath} and {pgm} ({grid.width} x {grid.height} cells at "
          f"{grid.resolution:g} m, {how})")
    return 0
