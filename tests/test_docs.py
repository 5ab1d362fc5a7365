"""Every code block of README.md and docs/getting-started.md runs, so the pages cannot rot.

* ``python`` blocks run as they stand, each in its own interpreter (a reader pastes one
  block at a time), in an empty directory, and must exit 0;
* ``sh`` blocks are checked line by line: ``python -c`` lines run; ``mssr ...`` lines must
  parse with the real command-line parser (they are not run: some need a robot);
  ``python examples/X.py ...`` lines must name an example and options its ``--help`` lists;
  ``make X`` lines a target of the Makefile; ``pip``, ``git clone`` and ``cd`` lines are
  set-up steps, left to the reader.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from mssr.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "docs" / "getting-started.md"]
FENCE = re.compile(r"^```([^\n]*)\n(.*?)^```\s*$", re.M | re.S)
SETUP = ("pip ", "git clone ", "cd ", ". .venv/bin/activate")


def _blocks(page: Path) -> list[tuple[str, str, int]]:
    """(language, code, line number) of every fenced block of ``page``."""
    text = page.read_text(encoding="utf-8")
    return [
        (m.group(1).strip(), m.group(2), text.count("\n", 0, m.start()) + 1)
        for m in FENCE.finditer(text)
    ]


def _cases(lang: str) -> list[pytest.param]:  # type: ignore[valid-type]
    return [
        pytest.param(page, code, id=f"{page.name}:{line}")
        for page in PAGES
        for kind, code, line in _blocks(page)
        if kind == lang
    ]


def test_every_block_is_python_or_sh() -> None:
    for page in PAGES:
        blocks = _blocks(page)
        assert blocks, f"{page.name} has no code block"
        for lang, _, line in blocks:
            assert lang in ("python", "sh"), f"{page.name}:{line}: a ```{lang} block is not run"


def test_the_pages_show_the_ekf_quick_start() -> None:
    for page in PAGES:
        code = "\n".join(c for lang, c, _ in _blocks(page) if lang == "python")
        for call in ("DiffDriveEKF(", ".predict(", ".update_heading(", ".update_position("):
            assert call in code, f"{page.name} has no quick start calling {call}"


@pytest.mark.parametrize(("page", "code"), _cases("python"))
def test_python_block_runs(page: Path, code: str, tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"a block of {page.name} failed:\n{code}\n{proc.stderr}"
    assert list(tmp_path.iterdir()) == []  # a snippet leaves nothing behind


def _commands(code: str) -> list[str]:
    """The command lines of an sh block (continuations joined, comments dropped)."""
    lines: list[str] = []
    pending = ""
    for raw in code.splitlines():
        line = pending + raw.strip()
        pending = ""
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        words = shlex.split(line, comments=True)
        if words:
            lines.append(shlex.join(words))
    return lines


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([a-z][\w-]*):", text, re.M))


@pytest.mark.parametrize(("page", "code"), _cases("sh"))
def test_sh_block_commands_exist(page: Path, code: str, tmp_path: Path) -> None:
    for command in _commands(code):
        words = shlex.split(command)
        # What follows a redirection or a pipe is the shell's, not the command's.
        for i, word in enumerate(words):
            if word in (">", ">>", "|", "<") or word.startswith((">", "|")):
                words = words[:i]
                break
        if command.startswith(SETUP):
            continue
        if words[0] == "make":
            assert set(words[1:]) <= _make_targets(), f"{page.name}: {command}"
        elif words[:2] == ["python", "-c"]:
            proc = subprocess.run([sys.executable, *words[1:]], cwd=tmp_path,
                                  capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0, f"{page.name}: {command}\n{proc.stderr}"
        elif words[0] == "python" and words[1].startswith("examples/"):
            script = ROOT / words[1]
            assert script.is_file(), f"{page.name}: {command}"
            proc = subprocess.run([sys.executable, str(script), "--help"], cwd=tmp_path,
                                  capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0, proc.stderr
            for option in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
                assert option in proc.stdout, f"{page.name}: {command}: no {option}"
        elif words[0] in ("mssr", ".venv/bin/mssr"):
            parser = build_parser(words[1] if len(words) > 1 else None)
            try:
                parser.parse_args(words[1:])
            except SystemExit as exc:
                pytest.fail(f"{page.name}: {command!r} does not parse (status {exc.code})")
        else:
            pytest.fail(f"{page.name}: no rule to check {command!r}")
