"""``mssr map plan`` and ``mssr map save``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mssr.cli import main
from mssr.messages import Header, LaserScan
from mssr.perception import GridMap, load_map, save_map
from mssr.sim.world import World


@pytest.fixture
def room_map(tmp_path: Path) -> Path:
    """A 6 m x 4 m map at 0.1 m, origin (-1, -2), with a wall x in [2, 2.1), y < 1."""
    data = np.zeros((40, 60), dtype=np.int8)
    data[:30, 30] = 100
    data[35:, 10:12] = -1
    ypath, _ = save_map(tmp_path / "room.yaml", GridMap(data, 0.1, (-1.0, -2.0)))
    return Path(ypath)


def test_plan_json_from_start_to_goal_exactly(room_map: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", "plan", str(room_map), "0,0", "3.53,-0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    pts = np.array(out["points"])
    assert pts[0].tolist() == [0.0, 0.0]
    assert pts[-1].tolist() == [3.53, -0.2]
    assert out["length_m"] == pytest.approx(float(np.hypot(*np.diff(pts, axis=0).T).sum()))
    # around the wall's top end (y = 1), never through it
    assert pts[:, 1].max() >= 1.0
    # the same path in text, with --radius inflating the wall
    assert main(["map", "plan", str(room_map), "0,0", "3.5,0", "--radius", "0.3"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].startswith("path ")
    assert text[1] == "0.0000 0.0000"


def test_plan_failures_and_bad_arguments(room_map: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["map", "plan", str(room_map), "0,0", "2.05,0"]) == 1
    assert "no path: goal (2.05, 0) is in an occupied cell" in capsys.readouterr().err
    assert main(["map", "plan", str(room_map), "0,0", "9,0", "--json"]) == 1
    assert "outside the map" in capsys.readouterr().err
    # the wall closes the map when the robot is too wide for the gap above it
    assert main(["map", "plan", str(room_map), "0,0", "3.5,0", "--radius", "1.05"]) == 1
    assert "unreachable" in capsys.readouterr().err
    assert main(["map", "plan", str(room_map), "0,0", "3.5,0", "--radius", "-1"]) == 2
    assert main(["map", "plan", str(room_map.parent / "none.yaml"), "0,0", "1,1"]) == 2
    with pytest.raises(SystemExit) as info:
        main(["map", "plan", str(room_map), "0,x", "1,1"])
    assert info.value.code == 2


def _recording(path: Path, with_map: bool) -> None:
    from mssr.record.writer import Recorder

    world = World.rectangle(4.0, 3.0)
    ang = np.radians(np.arange(-90.0, 90.5, 2.0))
    with Recorder(path) as rec:
        rec.tf_static(0, [("base_link", "laser", 0.2, 0.0, 0.4, 0.0)])
        for k in range(5):
            pose = (1.0 + 0.2 * k, 1.5, 0.1 * k)
            t = (k + 1) * 100_000_000
            rec.odometry("/odometry/filtered", t, pose)
            lx, ly = pose[0] + 0.2 * math.cos(pose[2]), pose[1] + 0.2 * math.sin(pose[2])
            r = world.raycast(lx, ly, pose[2] + ang, 8.0)
            rec.scan(LaserScan(Header(t, "laser"), ang[0], ang[-1], ang[1] - ang[0], 0.0, 0.1,
                               0.05, 8.0, r.astype(np.float32)))
        if with_map:
            from mssr.record import convert

            data = np.zeros((3, 4), dtype=np.int8)
            data[1, 2] = 100
            rec.write("/map", "nav_msgs/msg/OccupancyGrid",
                      convert.occupancy_grid(GridMap(data, 0.5, (-1.0, 0.5)), 600_000_000),
                      600_000_000)


def test_save_the_last_map_of_a_recording(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "run.mcap"
    _recording(rec, with_map=True)
    assert main(["map", "save", str(rec), str(tmp_path / "out.yaml")]) == 0
    assert "the last /map" in capsys.readouterr().out
    # --resolution asks for a rebuild from the scans (it was silently ignored)
    assert main(["map", "save", str(rec), str(tmp_path / "r.yaml"), "--resolution", "0.1"]) == 0
    assert "rebuilt from /scan" in capsys.readouterr().out
    assert load_map(tmp_path / "r.yaml").resolution == 0.1
    g = load_map(tmp_path / "out.yaml")
    assert g.origin == (-1.0, 0.5)
    assert g.data.tolist() == [[0, 0, 0, 0], [0, 0, 100, 0], [0, 0, 0, 0]]


def test_save_rebuilds_the_map_from_scans(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "run.mcap"
    _recording(rec, with_map=False)
    assert main(["map", "save", str(rec), str(tmp_path / "m.yaml"), "--resolution", "0.1"]) == 0
    assert "rebuilt from /scan" in capsys.readouterr().out
    g = load_map(tmp_path / "m.yaml")
    occ = g.occupied()
    # the room's walls are where the scans put them: x = 4 (ahead) is occupied
    cell = g.cell_of(3.98, 1.5)
    assert cell is not None
    assert occ[cell[0], cell[1] - 1: cell[1] + 2].any()
    inside = g.cell_of(2.5, 1.5)
    assert inside is not None
    assert g.data[inside] == 0
    assert main(["map", "save", str(rec), str(tmp_path / "m.png")]) == 2
    assert main(["map", "save", str(tmp_path / "none.mcap"), str(tmp_path / "x.yaml")]) == 2
