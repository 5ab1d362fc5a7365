"""``mssr map plan`` on maps made by other tools (issue 22, acceptance): a P5 PGM written
byte by byte with numpy, a PNG written by OpenCV, ``negate: 1``, a non-zero origin and
0.05 m cells. ``--json`` runs from the start point to the goal point exactly, in world
coordinates; with ``--radius 0`` the path never enters an occupied cell and is never longer
than the shortest 8-connected path that cuts no occupied cell's corner (a Dijkstra of our
own on the image as map_server reads it)."""

from __future__ import annotations

import contextlib
import heapq
import io
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mssr.cli import main

RES = 0.05
ORIGIN = (-3.2, 1.75)  # the lower-left pixel's corner, m


def _occupied_from_image(img: np.ndarray, negate: bool) -> np.ndarray:
    """map_server's trinary reading (occupied_thresh 0.65), rows flipped: row 0 lowest y."""
    p = img / 255.0 if negate else (255.0 - img) / 255.0
    return np.asarray((p > 0.65)[::-1])


def _dijkstra(occ: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> float:
    """Shortest 8-connected cell path (cells), no occupied corner cut."""
    h, w = occ.shape
    dist = np.full((h, w), np.inf)
    dist[s] = 0.0
    pq = [(0.0, s)]
    while pq:
        d, (r, c) = heapq.heappop(pq)
        if (r, c) == g:
            return d
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr == dc == 0) or not (0 <= rr < h and 0 <= cc < w) or occ[rr, cc]:
                    continue
                if dr and dc and (occ[r, cc] or occ[rr, c]):
                    continue
                nd = d + (math.sqrt(2.0) if dr and dc else 1.0)
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(pq, (nd, (rr, cc)))
    return math.inf


def _image(seed: int) -> np.ndarray:
    """A 48 x 64 pixel map (grey levels, 255 white = free): walls with doors and blocks."""
    rng = np.random.default_rng(seed)
    img = np.full((48, 64), 254, dtype=np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    for col in (16, 32, 48):  # three walls across, each with a door somewhere
        img[:, col] = 0
        door = int(rng.integers(3, 42))
        img[door:door + 3, col] = 254
    for _ in range(12):  # blocks, some grey (occupied at p = 0.8, free at p = 0.1)
        r, c = int(rng.integers(2, 44)), int(rng.integers(2, 60))
        img[r:r + 3, c:c + 2] = rng.choice([0, 50, 230])
    return img


def _write(tmp: Path, name: str, img: np.ndarray, negate: bool, fmt: str) -> Path:
    stored = (255 - img) if negate else img  # the same map, the other way round
    if fmt == "pgm":
        h, w = stored.shape
        (tmp / f"{name}.pgm").write_bytes(b"P5\n# by numpy\n%d %d\n255\n" % (w, h)
                                          + stored.astype(np.uint8).tobytes())
    else:
        import cv2

        assert cv2.imwrite(str(tmp / f"{name}.png"), stored)
    yaml = tmp / f"{name}.yaml"
    yaml.write_text(f"image: {name}.{fmt}\nresolution: {RES}\n"
                    f"origin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]\nnegate: {int(negate)}\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return yaml


def _plan(yaml: Path, start: tuple[float, float], goal: tuple[float, float]
          ) -> tuple[int, dict[str, object] | str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["map", "plan", str(yaml), "--radius", "0", "--json", "--",
                     f"{start[0]},{start[1]}", f"{goal[0]},{goal[1]}"])
    return code, json.loads(out.getvalue()) if code == 0 else err.getvalue()


def _cell(x: float, y: float) -> tuple[int, int]:
    return math.floor((y - ORIGIN[1]) / RES), math.floor((x - ORIGIN[0]) / RES)


@pytest.mark.parametrize(("seed", "negate", "fmt"),
                         [(1, False, "pgm"), (2, True, "pgm"), (3, False, "png"),
                          (4, True, "png")])
def test_radius_0_plans_match_our_dijkstra_on_other_tools_maps(
        tmp_path: Path, seed: int, negate: bool, fmt: str) -> None:
    img = _image(seed)
    occ = _occupied_from_image(img, negate=False)
    yaml = _write(tmp_path, f"m{seed}", img, negate, fmt)
    rng = np.random.default_rng(100 + seed)
    free = np.argwhere(~occ)
    checked = 0
    for _ in range(6):
        (r0, c0), (r1, c1) = free[rng.integers(len(free), size=2)]
        # anywhere inside the cells, world coordinates: the origin and resolution applied
        start = (ORIGIN[0] + (c0 + rng.uniform(0.05, 0.95)) * RES,
                 ORIGIN[1] + (r0 + rng.uniform(0.05, 0.95)) * RES)
        goal = (ORIGIN[0] + (c1 + rng.uniform(0.05, 0.95)) * RES,
                ORIGIN[1] + (r1 + rng.uniform(0.05, 0.95)) * RES)
        best = _dijkstra(occ, (int(r0), int(c0)), (int(r1), int(c1)))
        code, out = _plan(yaml, start, goal)
        if not math.isfinite(best):
            assert code == 1
            assert "unreachable" in str(out)
            continue
        assert code == 0, out
        assert isinstance(out, dict)
        pts = np.array(out["points"])
        assert tuple(pts[0]) == start  # exactly, not the cell's centre
        assert tuple(pts[-1]) == goal
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        assert out["length_m"] == pytest.approx(seg.sum(), abs=1e-6)
        # the end points' offsets from their cells' centres may add to the cell path
        ends = (math.hypot(start[0] - ORIGIN[0] - (c0 + 0.5) * RES,
                           start[1] - ORIGIN[1] - (r0 + 0.5) * RES)
                + math.hypot(goal[0] - ORIGIN[0] - (c1 + 0.5) * RES,
                             goal[1] - ORIGIN[1] - (r1 + 0.5) * RES))
        assert out["length_m"] <= best * RES + ends + 1e-6
        for p, q in itertools.pairwise(pts):
            for u in np.linspace(0.0, 1.0, int(np.linalg.norm(q - p) / (RES / 25)) + 2):
                r, c = _cell(*(p + (q - p) * u))
                assert not occ[r, c], (p, q, u)
        checked += 1
    assert checked >= 3


def test_a_plan_across_the_origin_offset_and_out_of_the_map(tmp_path: Path) -> None:
    img = np.full((40, 60), 254, dtype=np.uint8)
    img[:30, 30] = 0  # a wall from the top down to y = 1.75 + 10 cells
    yaml = _write(tmp_path, "wall", img, True, "png")
    start, goal = (ORIGIN[0] + 0.52, ORIGIN[1] + 1.03), (ORIGIN[0] + 2.61, ORIGIN[1] + 1.77)
    code, out = _plan(yaml, start, goal)
    assert code == 0
    assert isinstance(out, dict)
    pts = np.array(out["points"])
    assert pts[:, 1].min() <= ORIGIN[1] + 0.5 + 1e-9  # under the wall's end, in world coordinates
    code, err = _plan(yaml, start, (ORIGIN[0] - 0.01, ORIGIN[1] + 1.0))
    assert code == 1
    assert "outside the map" in str(err)


def test_map_save_keeps_the_resolution_its_author_wrote(tmp_path: Path) -> None:
    from mssr.perception import GridMap, load_map
    from mssr.record import convert
    from mssr.record.writer import Recorder

    data = np.zeros((30, 40), dtype=np.int8)
    data[10:12, 5:30] = 100
    rec = tmp_path / "run.mcap"
    with Recorder(rec) as r:  # /map carries its resolution as a float32
        r.write("/map", "nav_msgs/msg/OccupancyGrid",
                convert.occupancy_grid(GridMap(data, RES, ORIGIN), 1_000), 1_000)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["map", "save", str(rec), str(tmp_path / "saved.yaml")]) == 0
    assert "resolution: 0.05\n" in (tmp_path / "saved.yaml").read_text()  # not 0.0500000007
    g = load_map(tmp_path / "saved.yaml")
    assert (g.resolution, g.origin) == (RES, ORIGIN)
    assert g.data.tolist() == data.tolist()


def test_map_save_reads_a_recording_still_being_written(tmp_path: Path) -> None:
    """What docs/robot.md promises: a running robot's map saved from its recording (no
    MCAP footer yet: the chunks flushed so far)."""
    from mssr.perception import GridMap, load_map
    from mssr.record import convert
    from mssr.record.writer import Recorder

    data = np.zeros((20, 30), dtype=np.int8)
    data[5, 3:20] = 100
    rec_path = tmp_path / "running.mcap"
    with Recorder(rec_path) as rec:
        for k in range(3):
            data[6 + k, 3:20] = 100  # a map that grows
            t = (k + 1) * 1_000_000_000
            rec.write("/map", "nav_msgs/msg/OccupancyGrid",
                      convert.occupancy_grid(GridMap(data, RES, ORIGIN), t), t)
        rec.flush()
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["map", "save", str(rec_path), str(tmp_path / "now.yaml")]) == 0
        assert load_map(tmp_path / "now.yaml").data.tolist() == data.tolist()  # the last
