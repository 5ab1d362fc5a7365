"""Goals over Zenoh as an operator gives them (issue 22, acceptance): a second goal_pose
while the robot drives to the first replaces it and is reached; the status says what the
collision monitor does (action, nearest obstacle, sensor); a cancel stops the robot; a
viewer's subscription gets ``map``, ``plan`` and ``obstacles`` (ROS 2 CDR, rosbags reads
them)."""

from __future__ import annotations

import math
import threading
from typing import Any

import pytest
import zenoh

from mssr.record.types import TOPIC_TYPES, typestore
from test_telecontrol_link import zenoh_runtime  # noqa: F401 (Zenoh's threads before the leak check)


def test_a_new_goal_replaces_the_old_and_cancel_stops() -> None:
    from mssr.robot.config import paper_config
    from mssr.robot.loop import Runtime
    from mssr.sim.world import World
    from mssr.telecontrol import Operator, RobotLink
    from test_telecontrol_link import free_port, operator_cfg, robot_cfg, wait_for, zconfig

    world = World.rectangle(4.0, 4.0, origin=(-1.5, -2.0))
    port = free_port()
    cfg = paper_config().all_simulated().without("gps")
    first, second = (2.0, 1.4), (-0.6, -1.2, math.pi)
    with RobotLink(zconfig(robot_cfg(port, robot="goals"))) as link, \
            Runtime(cfg, commands=link.commands, simulated_clock=True, pace=8.0,
                    sim_world=world) as rt:
        rt.publishers.append(link.publisher(rt))
        summary: list[Any] = []
        runner = threading.Thread(target=lambda: summary.append(rt.run(120.0)))
        runner.start()
        got: dict[str, list[bytes]] = {"map": [], "plan": [], "obstacles": []}
        try:
            with zenoh.open(zconfig(operator_cfg(port))) as viewer, \
                    Operator(zconfig(operator_cfg(port)), "goals") as op:
                subs = [viewer.declare_subscriber(
                    f"mssr/goals/{k}",
                    lambda sample, k=k: got[k].append(sample.payload.to_bytes()))
                    for k in got]

                def status_when(want: str, goal: Any = None) -> dict[str, Any] | None:
                    st = op.status()
                    nav = st.get("navigation")
                    if not isinstance(nav, dict) or nav["state"] != want:
                        return None
                    if goal is not None and nav["goal"] != pytest.approx(list(goal)):
                        return None
                    return st

                op.go_to(*first)
                wait_for(lambda: status_when("driving", (*first, None)), "driving to 1", 30.0)
                op.go_to(*second)  # before the first is reached: it replaces it
                st = wait_for(lambda: status_when("reached", second), "goal 2 reached", 60.0)
                x, y, yaw = st["pose"]
                assert math.hypot(x - second[0], y - second[1]) < 0.3
                assert abs(math.remainder(yaw - second[2], math.tau)) < 0.3
                mon = st["monitor"]
                assert set(mon) >= {"action", "nearest_m", "sensor", "scale", "reason"}
                assert mon["action"] in ("free", "slow", "stop")
                if mon["nearest_m"] is None:  # nothing within the monitor's reach
                    assert (mon["sensor"], mon["reason"]) == ("", "")
                else:
                    assert mon["sensor"] in ("laser", "sonar", "3d", "map")
                assert 0.0 < st["nearest_sonar_m"] < 3.0  # the nearest of any sensor
                op.go_to(*first)
                wait_for(lambda: (status_when("driving", (*first, None)) or {}).get("v")
                         or None, "moving to 1 again", 30.0)
                op.cancel()
                idle = wait_for(lambda: status_when("idle"), "the goal cancelled", 30.0)
                assert idle["navigation"]["reason"] == "cancelled"
                wait_for(lambda: (abs(op.status()["v"]) < 1e-3) or None, "stopped", 30.0)
                for sub in subs:
                    sub.undeclare()
        finally:
            rt.request_stop("test over")
            runner.join(30.0)
    assert summary[0].collisions == 0
    ts = typestore()
    maps = [ts.deserialize_cdr(b, TOPIC_TYPES["/map"]) for b in got["map"]]
    assert maps
    assert {m.header.frame_id for m in maps} == {"map"}
    plans = [ts.deserialize_cdr(b, TOPIC_TYPES["/plan"]) for b in got["plan"]]
    ends = {(round(p.poses[-1].pose.position.x, 6), round(p.poses[-1].pose.position.y, 6))
            for p in plans}
    assert {first, second[:2]} <= ends  # the plans to both goals
    obstacles = [ts.deserialize_cdr(b, TOPIC_TYPES["/obstacles"]) for b in got["obstacles"]]
    assert any(m.markers for m in obstacles)
