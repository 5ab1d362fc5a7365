"""The robot runtime: ``mssr run`` drives the MSSR (or the simulated one) in real time.

* :mod:`mssr.robot.config`: the TOML configuration (:func:`load_config`,
  :func:`paper_config_text` for ``mssr run --print-config``);
* :mod:`mssr.robot.loop`: :class:`Runtime`, which opens the devices and runs the loop;
* :mod:`mssr.robot.health`: device states (ok / stale / failed), reader threads, reopening;
* :mod:`mssr.robot.outputs`: the per-cycle record for publishers, the summary;
* :mod:`mssr.robot.rig`: opening each kind of device through its driver;
* :mod:`mssr.robot.simrig`: simulated devices on virtual serial pairs (imported only when
  a device is ``"sim"``: the real-robot path never imports :mod:`mssr.sim`).

See ``docs/robot.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mssr._lazy import lazy_attributes

if TYPE_CHECKING:
    from mssr.robot.config import (
        RobotConfig,
        load_config,
        paper_config,
        paper_config_text,
        parse_config,
    )
    from mssr.robot.health import DeviceHealth
    from mssr.robot.loop import RunAbortedError, Runtime
    from mssr.robot.outputs import CycleRecord, Publisher, RunSummary
    from mssr.robot.rig import DeviceOpenError

# Names load on first use (PEP 562): reading a config does not import the drivers, the
# EKF or numba.
_HOMES = {
    "RobotConfig": "config",
    "load_config": "config",
    "paper_config": "config",
    "paper_config_text": "config",
    "parse_config": "config",
    "DeviceHealth": "health",
    "RunAbortedError": "loop",
    "Runtime": "loop",
    "CycleRecord": "outputs",
    "Publisher": "outputs",
    "RunSummary": "outputs",
    "DeviceOpenError": "rig",
}

__all__ = [
    "CycleRecord",
    "DeviceHealth",
    "DeviceOpenError",
    "Publisher",
    "RobotConfig",
    "RunAbortedError",
    "RunSummary",
    "Runtime",
    "load_config",
    "paper_config",
    "paper_config_text",
    "parse_config",
]


__getattr__, __dir__ = lazy_attributes(__name__, _HOMES)
