"""The EKF replay: robot_localization's 15-state filter re-run on the records of a log.

``replay_ekf(config, resolved, series, frames)`` prepares the configured inputs' measurements as
robot_localization would (masks, frames, differential/relative, IMU handling, two_d_mode), orders
them, and runs one of two engines that agree to 1e-9: ``fast`` (numba) and ``filterpy`` (the
reference). Only ``engine_filterpy`` imports filterpy; only ``engine_fast`` imports numba. It takes
records, not a log: ``pipeline.estimating.run_ekf(log, config)`` resolves the topics and reads them.
"""

from ddr_replay.estimation.replay import ENGINES, EkfRun, replay_ekf

__all__ = ["ENGINES", "EkfRun", "replay_ekf"]
