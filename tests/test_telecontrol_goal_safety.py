"""A navigation goal never outranks the operator in control: a goal that an anonymous peer
put (and left) is cancelled as soon as an operator holds a lease, so the holder's commands,
its stop included, are obeyed (found by review: the robot drove on to the anonymous goal
at 0.3 m/s while the holder backed up and then pressed stop)."""

from __future__ import annotations

import threading
from typing import Any

from test_telecontrol_link import zenoh_runtime  # noqa: F401 (Zenoh's threads before the leak check)


def test_an_anonymous_goal_ends_when_an_operator_takes_control() -> None:
    import zenoh

    from mssr.robot.config import paper_config
    from mssr.robot.loop import Runtime
    from mssr.sim.world import World
    from mssr.telecontrol import Operator, RobotLink
    from mssr.telecontrol.wire import encode_pose_stamped
    from test_telecontrol_link import free_port, operator_cfg, robot_cfg, wait_for, zconfig

    port = free_port()
    cfg = paper_config().all_simulated().without("gps")
    world = World.rectangle(6.0, 4.0, origin=(-1.5, -2.0))
    with RobotLink(zconfig(robot_cfg(port, robot="nav"))) as link, \
            Runtime(cfg, commands=link.commands, simulated_clock=True, pace=4.0,
                    sim_world=world) as rt:
        rt.publishers.append(link.publisher(rt))
        summary: list[Any] = []
        runner = threading.Thread(target=lambda: summary.append(rt.run(120.0)))
        runner.start()
        try:
            with Operator(zconfig(operator_cfg(port)), "nav") as op:
                def nav_state(want: str) -> dict[str, Any] | None:
                    nav = op.status().get("navigation")
                    return nav if isinstance(nav, dict) and nav["state"] == want else None

                # an anonymous peer (the LAN config allows plain requests) puts one goal
                # and leaves
                with zenoh.open(zconfig(operator_cfg(port))) as peer:
                    goal = encode_pose_stamped(3.5, 0.0, None)

                    def put_until_driving() -> dict[str, Any] | None:
                        peer.put("mssr/nav/goal_pose", goal)  # (lost until it connected)
                        return nav_state("driving")

                    wait_for(put_until_driving, "driving to the anonymous goal")
                op.hold(-0.1, 0.0)  # the operator acquires control and backs up
                idle = wait_for(lambda: nav_state("idle"), "the anonymous goal cancelled")
                assert idle["reason"] == "cancelled"
                wait_for(lambda: op.status()["v"] < 0.0 or None, "the holder's command obeyed")
                op.stop()
                stopped = wait_for(lambda: abs(op.status()["v"]) < 1e-3 or None,
                                   "the holder's stop obeyed")
                assert stopped
                assert nav_state("idle") is not None  # the goal did not come back
        finally:
            rt.request_stop("test over")
            runner.join(30.0)
    assert any("anonymous goal is cancelled" in e for e in summary[0].events)
