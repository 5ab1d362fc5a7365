"""Simulators: a world model, a simulated robot, and devices on virtual serial links.

Each device simulator speaks the real wire protocol on one end of a
:func:`mssr.transport.virtual_serial_pair`, so an unmodified driver talks to it.
"""

from mssr.sim.robot import RobotState, SimClock, SimulatedRobot
from mssr.sim.world import Landmark, World

__all__ = ["Landmark", "RobotState", "SimClock", "SimulatedRobot", "World"]
