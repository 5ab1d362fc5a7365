"""Sensor fusion: the paper's EKF (numba kernels and typed wrappers), noise models, runners."""
