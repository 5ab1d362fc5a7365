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
