from __future__ import annotations

import subprocess
import sys

import pytest

import mssr
from mssr.cli import main


def test_version_via_python_m() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "mssr", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"mssr {mssr.__version__}"


def test_no_command_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_unknown_command_is_an_argparse_error() -> None:
    with pytest.raises(SystemExit) as info:
        main(["no-such-command"])
    assert info.value.code == 2


def _fake_command(body: str) -> str:
    """Python source that registers a subcommand ``fake`` running ``body`` and calls main."""
    return (
        "import sys, types\n"
        "from mssr import cli\n"
        "mod = types.ModuleType('fake_cmd')\n"
        "def run(args):\n"
        f"    {body}\n"
        "    return 0\n"
        "def register(sub):\n"
        "    p = sub.add_parser('fake', help='x'); p.set_defaults(func=run)\n"
        "mod.register = register\n"
        "sys.modules['fake_cmd'] = mod\n"
        "cli.SUBCOMMANDS['fake'] = ('fake_cmd', 'x')\n"
        "raise SystemExit(cli.main(sys.argv[1:]))\n"
    )


def test_help_and_version_import_no_subcommand() -> None:
    code = (
        "import sys\n"
        "from mssr.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('cv2', 'pymodbus', 'numba', 'mssr.commands.omni')"
        " if m in sys.modules), file=sys.stderr)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stderr.strip() == "[]"
    assert all(name in out.stdout for name in ("demo", "gps", "lms", "omni", "board", "bench"))


def test_errors_are_one_line_with_the_command_and_exit_status() -> None:
    cases = [
        ("from mssr.errors import ConfigurationError; raise ConfigurationError('speed 9')", 2),
        ("from mssr.errors import DeviceError; raise DeviceError('no answer from /dev/x')", 1),
        ("open('/nonexistent/dir/file')", 1),
        ("raise KeyError('boom')", 1),
    ]
    for body, status in cases:
        out = subprocess.run(
            [sys.executable, "-c", _fake_command(body), "fake"], capture_output=True, text=True
        )
        assert out.returncode == status, (body, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1, out.stderr
        assert lines[0].startswith("mssr fake: ")
        assert "Traceback" not in out.stderr


def test_debug_shows_the_traceback() -> None:
    body = "raise KeyError('boom')"
    out = subprocess.run(
        [sys.executable, "-c", _fake_command(body), "--debug", "fake"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 1
    assert "Traceback" in out.stderr
    assert "KeyError: 'boom'" in out.stderr


def test_output_into_a_closed_pipe_ends_quietly() -> None:
    body = "[print('line', i) for i in range(200000)]"
    proc = subprocess.Popen(
        [sys.executable, "-c", _fake_command(body), "fake"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline() == b"line 0\n"
    proc.stdout.close()  # like `| head -1`
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert err == b""


def test_a_group_without_action_shows_its_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gps"]) == 2
    out = capsys.readouterr().out
    assert out.startswith("usage: mssr gps")
    assert "decode" in out
