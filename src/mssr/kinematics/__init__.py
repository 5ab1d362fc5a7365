"""Differential-drive kinematics: wheel geometry and the odometry integrator."""
