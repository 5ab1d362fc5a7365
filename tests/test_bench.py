"""``mssr bench``: discovery of benchmarks/bench_*.py and running them (text and JSON)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from mssr.commands import bench
from mssr.errors import ConfigurationError

REPO_BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"

TOY = '''
import argparse, json, time

def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--json", action="store_true")
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    n = 1000 if a.quick else 10000
    t0 = time.perf_counter()
    total = sum(range(n))
    dt = time.perf_counter() - t0
    if a.json:
        print(json.dumps({"area": "toy", "n": n, "total": total, "seconds": dt}))
    else:
        print(f"sum of {n}: {total} in {dt:.6f} s")
    return 0
'''


PLAIN = '''
import argparse, json

def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    print(json.dumps({"area": "plain", "ok": True}, indent=2) if a.json else "plain table")
    return 0
'''


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="mssr")
    bench.register(parser.add_subparsers())
    return parser.parse_args(["bench", *argv])


@pytest.fixture
def bench_dir(tmp_path: Path) -> Path:
    (tmp_path / "bench_toy.py").write_text(TOY)
    (tmp_path / "bench_broken.py").write_text("def main(argv=None):\n    return 3\n")
    (tmp_path / "bench_raises.py").write_text("def main(argv=None):\n    raise RuntimeError('x')\n")
    (tmp_path / "bench_plain.py").write_text(PLAIN)
    (tmp_path / "helper.py").write_text("")  # not a benchmark
    return tmp_path


def test_finds_the_repository_benchmarks() -> None:
    d = bench.find_benchmarks_dir()
    assert d.resolve() == REPO_BENCHMARKS
    assert "fusion" in bench.find_benchmarks(d)


def test_discovery_and_list(bench_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert list(bench.find_benchmarks(bench_dir)) == ["broken", "plain", "raises", "toy"]
    args = _parse("--dir", str(bench_dir), "--list")
    assert args.func(args) == 0
    assert "toy" in capsys.readouterr().out
    with pytest.raises(ConfigurationError, match="nowhere"):
        bench.find_benchmarks_dir(str(bench_dir / "nowhere"))


def test_runs_one_by_name_as_text(bench_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse("toy", "--dir", str(bench_dir), "--quick")
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "== toy" in out
    assert "sum of 1000: 499500" in out


def test_json_combines_every_benchmark(bench_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse("--dir", str(bench_dir), "--json")
    assert args.func(args) == 1  # bench_broken returned 3, bench_raises raised
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["toy"]["total"] == 49995000
    assert out["plain"] == {"area": "plain", "ok": True}
    assert out["failed"] == ["broken", "raises"]
    assert "benchmark raises failed: RuntimeError" in captured.err


def test_quick_is_dropped_for_benchmarks_without_it(
    bench_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _parse("plain", "toy", "--dir", str(bench_dir), "--quick", "--json")
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plain"]["ok"] is True
    assert out["toy"]["n"] == 1000  # toy knows --quick


def test_unknown_name(bench_dir: Path) -> None:
    args = _parse("nope", "--dir", str(bench_dir))
    with pytest.raises(ConfigurationError, match=r"'nope'.*have: broken, plain, raises, toy"):
        args.func(args)


def test_bench_fusion_quick_json(capsys: pytest.CaptureFixture[str]) -> None:
    args = _parse("fusion", "--quick", "--json")
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)["fusion"]
    assert out["area"] == "fusion"
    rows = {r["name"]: r for r in out["rows"]}
    for name in (
        "run_ekf per step (predict+pose update)",
        "Python predict+update_pose cycle",
        "integrate_odometry per step",
        "run_ekf_many, 1 thread(s), per filter-step",
        "warm-cache import + first EKF step (in process)",
    ):
        assert math.isfinite(rows[name]["value"])
        assert rows[name]["value"] > 0
    raw = out["raw"]
    # The three EKFs compute the same model: the jitted one matches numpy and FilterPy.
    assert raw["parity_numpy_max_abs"] < 1e-9
    if "parity_filterpy_max_abs" in raw:
        assert raw["parity_filterpy_max_abs"] < 1e-9
    assert rows["run_ekf per step (predict+pose update)"]["speedup_vs_baseline"] > 1


ECHO = '''
import argparse, json

def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--json", action="store_true")
    p.add_argument("--data")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--polls", type=int, default=100)
    a = p.parse_args(argv)
    print(json.dumps({"data": a.data, "repeat": a.repeat, "polls": a.polls}))
    return 0
'''


def test_options_are_forwarded_to_the_benchmarks_that_take_them(
    bench_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (bench_dir / "bench_echo.py").write_text(ECHO)
    args = _parse("echo", "plain", "--dir", str(bench_dir), "--json", "--data", str(bench_dir),
                  "--repeat", "2", "--quick")
    assert args.func(args) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["echo"] == {"data": str(bench_dir), "repeat": 2, "polls": 100}
    assert out["plain"] == {"area": "plain", "ok": True}  # ran without what it does not take
    assert "benchmark plain takes no --data" in captured.err
    assert "takes no --quick" not in captured.err  # --quick is only a hint
    args = _parse("echo", "--dir", str(bench_dir), "--json", "--args", "--polls 7 --repeat 3")
    assert args.func(args) == 0
    assert json.loads(capsys.readouterr().out)["echo"] == {
        "data": None, "repeat": 3, "polls": 7
    }
    assert bench.accepted_options(bench._load("echo", bench_dir / "bench_echo.py")) >= {
        "--json", "--data", "--repeat", "--polls"
    }


def test_quick_is_one_round_for_a_benchmark_with_repeat_only(
    bench_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (bench_dir / "bench_echo.py").write_text(ECHO)
    args = _parse("echo", "toy", "--dir", str(bench_dir), "--json", "--quick")
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["echo"]["repeat"] == 1  # no --quick of its own: one round
    assert out["toy"]["n"] == 1000  # its own --quick
    assert set(out["seconds"]) == {"echo", "toy"}
    args = _parse("echo", "toy", "--dir", str(bench_dir), "--quick")
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "(echo: " in text
    assert "2 of 2 benchmarks ran in" in text


def test_bad_forwarded_options_are_one_line_errors(bench_dir: Path) -> None:
    for argv, word in (
        (["--repeat", "0"], "--repeat"),
        (["--data", str(bench_dir / "absent")], "--data"),
        (["--data", str(next(bench_dir.iterdir()))], "is not a directory"),
        (["--args", "'unclosed"], "--args"),
    ):
        args = _parse("toy", "--dir", str(bench_dir), *argv)
        with pytest.raises(ConfigurationError, match=word):
            args.func(args)


def test_the_mssr_command_forwards_and_exits_0_when_every_benchmark_ran(
    bench_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mssr.cli import main

    (bench_dir / "bench_echo.py").write_text(ECHO)
    assert main(["bench", "echo", "toy", "--dir", str(bench_dir), "--quick",
                 "--args=--polls 3"]) == 1  # toy does not know --polls: it failed
    assert main(["bench", "echo", "plain", "--dir", str(bench_dir), "--repeat", "4"]) == 0
    out = capsys.readouterr().out
    assert '"repeat": 4' in out
    assert "plain table" in out


def test_bench_omni_runs_without_shared_data(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    mod = bench._load("omni", REPO_BENCHMARKS / "bench_omni.py")
    monkeypatch.setattr(mod, "IMAGE", tmp_path / "absent.jpg")
    img, source = mod._frame()
    assert img.shape == (1080, 1920, 3)
    assert "shipped with mssr" in source
    res = mod.measure(1)
    assert res["source"] == source
    assert res["panorama"] == [2048, 305]
    assert all(math.isfinite(v) and v > 0 for v in res["times_ms"].values())
    assert isinstance(res["target_met"], bool)
