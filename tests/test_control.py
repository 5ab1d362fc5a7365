"""mssr.control: importing it loads no simulator and no driver."""

from __future__ import annotations

import subprocess
import sys


def test_control_and_the_pipeline_import_no_simulator_and_no_driver() -> None:
    code = (
        "import sys, mssr.control, mssr.fusion.pipeline; "
        "print(sorted(m for m in sys.modules if m.startswith(('mssr.sim', 'mssr.drivers', "
        "'pymodbus', 'cv2'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
