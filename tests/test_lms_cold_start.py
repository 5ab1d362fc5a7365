"""A simulated LMS answers the driver's first probe even when numba's cache is cold.

From an empty cache the codec's kernels compile for seconds on a slow machine. The
simulator compiles them before it serves (a real scanner answers at once); before that, the
compile ran in its serve thread and the driver's probe gave up at every baud rate
("no LMS 2xx answered"), so the first example run in a fresh clone failed.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "laser_scan.py"


def test_first_scan_from_a_cold_numba_cache(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), "--out", str(tmp_path / "scan.csv")],
        capture_output=True, text=True, env=env, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "361 beams" in out.stdout
    assert (tmp_path / "scan.csv").read_text().count("\n") >= 361
