"""Every script in examples/ runs, against the simulators, with a short duration.

Each example is run as a user runs it, in a subprocess (``python examples/X.py ...``), so
its imports, argument parsing and exit status are exercised exactly as on the command line.
"""

from __future__ import annotations

import ast
import json
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from mssr.data import data_path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
FIXTURES = ROOT / "tests" / "fixtures"


def run(script: str, *args: str, cwd: Path) -> str:
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True, text=True, timeout=120, cwd=cwd,
    )
    assert proc.returncode == 0, f"{script} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


SCRIPTS = sorted(p.name for p in EXAMPLES.glob("*.py"))


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


# Every example's ``--help`` in one interpreter (``python X.py --help`` each, as runpy runs
# a script: ``__name__ == "__main__"``, ``sys.argv`` its own): nine interpreters importing
# numba, OpenCV and mssr cost ~15 s of the suite for the same output.
_HELP = r"""
import contextlib, io, json, runpy, sys
out = {}
for path in sys.argv[1:]:
    buf = io.StringIO()
    sys.argv = [path, "--help"]
    code = "no exit"
    with contextlib.redirect_stdout(buf):
        try:
            runpy.run_path(path, run_name="__main__")
        except SystemExit as exc:
            code = exc.code
    out[path] = {"code": code, "out": buf.getvalue()}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def helps(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, object]]:
    """Each script's ``--help`` exit status and output (run in an empty directory, which
    stays empty)."""
    cwd = tmp_path_factory.mktemp("help")
    proc = subprocess.run(
        [sys.executable, "-c", _HELP, *(str(EXAMPLES / s) for s in SCRIPTS)],
        capture_output=True, text=True, timeout=120, cwd=cwd,
    )
    assert proc.returncode == 0, proc.stderr
    assert _files(cwd) == set()
    got: dict[str, dict[str, object]] = json.loads(proc.stdout)
    return {Path(k).name: v for k, v in got.items()}


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_example_says_what_it_does(script: str,
                                         helps: dict[str, dict[str, object]]) -> None:
    got = helps[script]
    assert got["code"] == 0
    out = str(got["out"])
    first = ast.get_docstring(ast.parse((EXAMPLES / script).read_text()))
    assert first is not None
    summary = " ".join(first.split("\n\n")[0].split())
    assert summary in " ".join(out.split())  # the docstring's first paragraph
    assert "usage:" in out


def test_every_example_is_covered_here() -> None:
    scripts = {p.name for p in EXAMPLES.glob("*.py")}
    covered = {
        "odometry.py", "ekf_compass.py", "laser_scan.py", "sweep_ply.py", "gps_enu.py",
        "sonar_stop.py", "mrclam.py", "omni_panorama.py", "omni_ocam.py",
    }
    assert scripts == covered


def test_odometry(tmp_path: Path) -> None:
    out = run("odometry.py", "--duration", "6", cwd=tmp_path)
    assert "position error vs ground truth" in out
    final = float(out.split("final ")[1].split(" m")[0])
    assert final < 0.2  # 6 s of driving: dead reckoning has not drifted far yet


def test_ekf_compass_beats_odometry(tmp_path: Path) -> None:
    out = run("ekf_compass.py", "--duration", "12", cwd=tmp_path)
    lines = {ln.split(":")[0].strip(): ln for ln in out.splitlines() if "heading RMSE" in ln}
    def rmse(name: str) -> float:
        return float(lines[name].split("heading RMSE ")[1].split(" deg")[0])
    assert rmse("EKF + compass") < rmse("odometry")


def test_laser_scan_writes_csv(tmp_path: Path) -> None:
    out = run("laser_scan.py", "--out", "scan.csv", cwd=tmp_path)
    assert "361 beams" in out
    rows = (tmp_path / "scan.csv").read_text().splitlines()
    assert rows[0] == "angle_rad,range_m,flags"
    assert len(rows) == 362


def test_sweep_writes_a_ply_point_cloud(tmp_path: Path) -> None:
    run("sweep_ply.py", "--period", "0.5", "--out", "sweep.ply", cwd=tmp_path)
    data = (tmp_path / "sweep.ply").read_bytes()
    header, _, body = data.partition(b"end_header\n")
    assert b"format binary_little_endian 1.0" in header
    n = int(header.split(b"element vertex ")[1].split(b"\n")[0])
    assert n > 1000
    assert len(body) == n * 3 * 4  # float32 x, y, z
    x, y, z = struct.unpack_from("<3f", body)
    assert all(abs(v) < 20 for v in (x, y, z))


def test_gps_track_from_a_capture_and_from_the_simulator(tmp_path: Path) -> None:
    capture = FIXTURES / "gpsd"
    logs = sorted(capture.glob("*.log"))
    assert logs
    out = run("gps_enu.py", str(logs[0]), "--out", "track.csv", cwd=tmp_path)
    assert "fixes" in out or "no valid fix" in out
    out = run("gps_enu.py", "--duration", "4", "--out", "sim.csv", cwd=tmp_path)
    assert out.startswith("4 fixes")
    assert len((tmp_path / "sim.csv").read_text().splitlines()) == 5


def test_sonar_stop_stops_before_the_wall(tmp_path: Path) -> None:
    out = run("sonar_stop.py", cwd=tmp_path)
    assert "stopped" in out
    gap = float(out.split("to the wall: ")[1].split(" m")[0])
    assert 0.3 < gap < 0.7


def test_mrclam_replay_on_the_shipped_excerpt(tmp_path: Path) -> None:
    out = run("mrclam.py", str(data_path("mrclam")), "--robot", "3", "--duration", "20",
              "--json", cwd=tmp_path)
    result = json.loads(out)
    assert result["ekf"]["position_rmse_m"] < result["dead_reckoning"]["position_rmse_m"]
    assert 0.0 < result["accepted_fraction"] <= 1.0
    # No arguments: the same excerpt, robot 3, every row of it.
    whole = json.loads(run("mrclam.py", "--json", cwd=tmp_path))
    assert whole["robot"] == result["robot"] == 3
    assert whole["duration_s"] > result["duration_s"]
    assert _files(tmp_path) == set()


def test_omni_panorama(tmp_path: Path) -> None:
    image = data_path("omni/example_960x540.jpg")
    run("omni_panorama.py", str(image), "--out", "pano.png", "--width", "720", cwd=tmp_path)
    assert (tmp_path / "pano.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("script", "written"),
    [("omni_panorama.py", "omni_panorama.png"), ("omni_ocam.py", "omni_ocam.png")],
)
def test_omni_examples_run_with_no_arguments(tmp_path: Path, script: str, written: str) -> None:
    out = run(script, cwd=tmp_path)
    target = tmp_path / "demo-output" / written
    assert f"wrote {target}" in out
    assert _files(tmp_path) == {f"demo-output/{written}"}
    assert target.stat().st_size > 10_000


def test_outputs_default_to_demo_output_which_git_ignores(tmp_path: Path) -> None:
    run("laser_scan.py", cwd=tmp_path)
    assert _files(tmp_path) == {"demo-output/laser_scan.csv"}
    ignore = (ROOT / ".gitignore").read_text().splitlines()
    assert "demo-output/" in ignore  # a run from the repository leaves git status clean


def test_data_path_names_what_is_shipped() -> None:
    from mssr.errors import ConfigurationError

    assert (data_path("mrclam") / "Robot3_Odometry.dat").is_file()
    assert data_path("omni/calib_results.txt").read_text().startswith("#polynomial")
    with pytest.raises(ConfigurationError, match=r"'omni/nope\.jpg'.*omni/example_960x540\.jpg"):
        data_path("omni/nope.jpg")
