"""Each board has its own health (issue 23, item 6): a dead sensor board (no sonars, no
compass relay) while the motor controllers answer is ``board.sensors: failed`` next to
``board: ok``, in the runtime's health, its events, the Zenoh status and the diagnostics."""

from __future__ import annotations

import time
from typing import Any

from mssr.robot.config import paper_config
from mssr.robot.health import FAILED, OK, HealthTracker, PartHealth
from mssr.robot.loop import Runtime
from mssr.robot.outputs import CycleRecord


def test_part_health_fails_and_comes_back() -> None:
    part = PartHealth(HealthTracker("board.sensors", "mssr_sensor_board", stale_after=0.5),
                      fail_after=0.5, gone="no sonars", now=0.0)
    assert part.update(True, 0.1) is None
    assert part.tracker.snapshot(0.1).state == OK
    assert part.update(False, 0.4) is None  # not silent long enough
    assert part.update(False, 0.7) == "board.sensors: failed (no sonars)"
    assert part.update(False, 0.8) is None  # said once
    snap = part.tracker.snapshot(0.8)
    assert (snap.state, snap.last_error) == (FAILED, "no sonars")
    assert part.update(True, 0.9) == "board.sensors: answering again"
    assert part.tracker.snapshot(0.9).state == OK


def test_a_dead_sensor_board_is_named_in_the_health() -> None:
    seen: dict[str, Any] = {}
    with Runtime(paper_config().all_simulated(), simulated_clock=True) as rt:
        assert rt.rig is not None
        board = rt.rig.sims["board"]

        def script(rec: CycleRecord) -> None:
            if rec.cycle == 3:
                seen["before"] = {n: h.state for n, h in rt.health(rec.t).items()}
                board.set_present(board.sensor_id, False)
            elif rec.cycle >= 20 and "dead" not in seen and (
                    any("board.sensors: failed" in e for e in rt.events)
                    or time.monotonic() > give_up):
                # (health counts silence on the wall clock: flat out, 17 simulated cycles
                # may take less than the part's fail_after, so wait for its failure)
                seen["dead"] = {n: h.state for n, h in rt.health().items()}
                seen["sonar"] = rec.board.sonar if rec.board is not None else "no poll"
                board.set_present(board.sensor_id, True)
            elif "dead" in seen and (any("answering again" in e for e in rt.events)
                                     or time.monotonic() > give_up):
                rt.request_stop("seen")  # the master probes the dead board on its back-off

        give_up = time.monotonic() + 30.0
        rt.publishers.append(script)
        summary = rt.run()
    assert seen["before"]["board.sensors"] == OK
    assert seen["dead"]["board"] == OK  # the motor controllers answer: odometry goes on
    assert seen["dead"]["board.sensors"] == FAILED
    assert seen["sonar"] is None
    assert any("board.sensors: failed (no answer from the sensor board" in e
               for e in summary.events)
    assert any("board.sensors: answering again" in e for e in summary.events)
    assert summary.devices["board.sensors"].state == OK
    assert summary.devices["board"].state == OK
