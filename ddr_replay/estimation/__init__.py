"""The EKF replay: robot_localization's 15-state filter re-run on a log.

``run_ekf(log, config)`` reads the configured inputs, prepares their measurements as
robot_localization would (masks, frames, differential/relative, IMU handling, two_d_mode), orders
them, and runs one of two engines that agree to 1e-9: ``fast`` (numba) and ``filterpy`` (the
reference). Only ``engine_filterpy`` imports filterpy; only ``engine_fast`` imports numba.
"""

from ddr_replay.estimation.replay import ENGINES, EkfRun, run_ekf

__all__ = ["ENGINES", "EkfRun", "run_ekf"]
