"""``mssr omni`` subcommands (parsed by the module's own ``register``) and the example."""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
from pathlib import Path

import cv2
import pytest

from mssr.commands import omni
from mssr.data import data_path
from mssr.errors import ConfigurationError
from mssr.sim.omnicam import SimulatedOmniCamera, default_geometry
from mssr.sim.robot import SimulatedRobot
from mssr.sim.world import World

FIXTURE = data_path("omni/example_960x540.jpg")
EXAMPLE = Path(__file__).parent.parent / "examples" / "omni_panorama.py"


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="mssr")
    omni.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_unwarp_writes_the_panorama(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pano.png"
    rc = _run(["omni", "unwarp", str(FIXTURE), "--center", "487,273", "--radii", "117.5,270",
               "--width", "1024", "-o", str(out)])
    assert rc == 0
    pano = cv2.imread(str(out))
    assert pano.shape == (152, 1024, 3)
    assert "1024x152" in capsys.readouterr().out


def test_bearings_json_of_a_simulated_image(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    world = World.rectangle(8.0, 6.0, landmarks=World.default_landmarks(8.0, 6.0))
    robot = SimulatedRobot(world, pose=(3.0, 2.0, 0.5))
    g = default_geometry((640, 480))
    path = tmp_path / "omni.png"
    with SimulatedOmniCamera(robot, g) as cam:
        cv2.imwrite(str(path), cam.render())
        truth = cam.true_bearings()
    rc = _run(["omni", "bearings", str(path), "--center", f"{g.cx},{g.cy}",
               "--radii", f"{g.r_inner},{g.r_outer}", "--json"])
    assert rc == 0
    found = json.loads(capsys.readouterr().out)
    by_colour = {"red": 1, "green": 2, "blue": 3, "yellow": 4}
    assert sorted(d["label"] for d in found) == sorted(by_colour)
    for d in found:
        err = math.remainder(d["bearing"] - truth[by_colour[d["label"]]], 2 * math.pi)
        assert abs(err) < math.radians(1.0)
    # A custom HSV range, plain-text output.
    rc = _run(["omni", "bearings", str(path), "--center", f"{g.cx},{g.cy}",
               "--radii", f"{g.r_inner},{g.r_outer}", "--color", "pole=50,100,100:70,255,255"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "pole" in text
    assert "bearing" in text


def test_calibrate_and_backends(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["omni", "calibrate", str(FIXTURE), "--json"]) == 0
    cal = json.loads(capsys.readouterr().out)
    assert cal["center"][0] == pytest.approx(490.0, abs=6.0)
    assert _run(["omni", "calibrate", str(FIXTURE)]) == 0
    assert "--center" in capsys.readouterr().out
    assert _run(["omni", "backends", "--json"]) == 0
    assert "FFMPEG" in json.loads(capsys.readouterr().out)["stream"]


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="does not exist"):
        _run(["omni", "unwarp", str(tmp_path / "x.png"), "--center", "1,2", "--radii", "3,4",
              "-o", str(tmp_path / "o.png")])
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(ConfigurationError, match="decode"):
        _run(["omni", "bearings", str(bad), "--center", "1,2", "--radii", "3,4"])
    with pytest.raises(SystemExit):
        _run(["omni", "unwarp", str(FIXTURE), "--center", "1", "--radii", "3,4", "-o", "o.png"])
    with pytest.raises(SystemExit):
        _run(["omni", "bearings", str(FIXTURE), "--center", "1,2", "--radii", "3,4",
              "--color", "nonsense"])
    with pytest.raises(ConfigurationError, match="r_outer"):
        _run(["omni", "unwarp", str(FIXTURE), "--center", "1,2", "--radii", "5,4",
              "-o", str(tmp_path / "o.png")])


def test_example_writes_the_panorama(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("omni_panorama", EXAMPLE)
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "pano.png"
    assert mod.main([str(FIXTURE), "--out", str(out), "--width", "1024"]) == 0
    pano = cv2.imread(str(out))
    assert pano.shape[1] == 1024
    assert pano.shape[0] > 100


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Run ``mssr omni ...`` as the command does; return (status, stderr)."""
    from mssr.cli import main

    rc = main(["omni", *argv])
    return rc, capsys.readouterr().err


RING = ["--center", "487,273", "--radii", "117.5,270"]


@pytest.mark.parametrize(
    ("out", "words"),
    [
        ("x.txt", ["-o/--out", "x.txt", "'.txt'"]),
        ("", ["-o/--out", "is a directory"]),
        ("missing/p.png", ["-o/--out", "missing", "does not exist"]),
        ("noext", ["-o/--out", "noext", "extension"]),
    ],
)
def test_unwarp_refuses_an_unusable_output_in_one_line_before_reading(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], out: str, words: list[str]
) -> None:
    target = tmp_path / out if out else tmp_path
    # The image does not exist either: the output is checked first, before any work.
    rc, err = _cli(["unwarp", str(tmp_path / "nope.jpg"), *RING, "-o", str(target)], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert err.startswith("mssr omni unwarp: error: ")
    for w in words:
        assert w in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--width", "100000000"], ["--width", "100000000"]),
        (["--height", "1"], ["--height", "1"]),
        (["--width", "30000", "--height", "30000"], ["--width 30000", "--height 30000"]),
    ],
)
def test_unwarp_bounds_the_panorama_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: list[str]
) -> None:
    out = tmp_path / "p.png"
    rc, err = _cli(["unwarp", str(FIXTURE), *RING, *args, "-o", str(out)], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    for w in words:
        assert w in err
    assert not out.exists()


def test_unwarp_refuses_radii_beyond_the_image(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "p.png"
    rc, err = _cli(["unwarp", str(FIXTURE), "--center", "487,273", "--radii", "40,1e9",
                    "-o", str(out)], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert "--radii 40,1e+09" in err
    assert "960x540" in err
    # The same for bearings, where the ring alone sets the panorama size.
    rc, err = _cli(["bearings", str(FIXTURE), "--center", "487,273", "--radii", "40,1e9"], capsys)
    assert rc == 2
    assert "--radii" in err



@pytest.mark.parametrize("center", ["1e9,1e9", "-5000,-5000", "960,10"])
def test_unwarp_refuses_a_centre_outside_the_image(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], center: str
) -> None:
    # the ring is measured from the centre: outside the image it gave an all-black panorama
    out = tmp_path / "p.png"
    rc, err = _cli(["unwarp", str(FIXTURE), f"--center={center}", "--radii", "100,400",
                    "-o", str(out)], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert "is outside the 960x540 image (0..959, 0..539)" in err
    assert not out.exists()


def test_unwarp_library_bounds_name_the_size() -> None:
    from mssr.drivers.omnicam.unwarp import MAX_PIXELS, MAX_SIDE, Unwarper

    with pytest.raises(ConfigurationError, match=r"width must be an int in 8\.\.32766"):
        Unwarper((10.0, 10.0), 5.0, 9.0, 100_000_000)
    with pytest.raises(ConfigurationError, match="height"):
        Unwarper((10.0, 10.0), 40.0, 1e9, 64)  # default height: one row per radial pixel
    with pytest.raises(ConfigurationError, match=str(MAX_PIXELS)):
        Unwarper((10.0, 10.0), 5.0, 9.0, MAX_SIDE, height=MAX_SIDE)


@pytest.mark.parametrize("action", ["calibrate", "bearings"])
def test_an_image_argument_that_is_a_directory_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], action: str
) -> None:
    extra = RING if action == "bearings" else []
    rc, err = _cli([action, str(tmp_path), *extra], capsys)
    assert rc == 2
    assert err.count("\n") == 1
    assert f"IMAGE {str(tmp_path)!r} is a directory" in err
    assert "does not exist" not in err
    rc, err = _cli([action, str(tmp_path / "none.jpg"), *extra], capsys)
    assert rc == 2
    assert "IMAGE" in err
    assert "does not exist" in err
