"""``Measurements``: the queue entries of robot_localization, as a struct of arrays.

Each row is one part of one message (an Odometry gives a pose part and a twist part, an Imu up to
three), already in the filter's frames: masks rotated, covariances rotated, differential poses turned
into velocities, two_d_mode pseudo-measurements set. What depends on the filter's state at the time
(the lever arm of a twist, gravity when the IMU gives no orientation) is applied by the engines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddr_replay.estimation.state import MIN_VARIANCE, TWO_D_INDICES, TWO_D_VARIANCE  # noqa: F401 - re-exported

PART_POSE, PART_TWIST, PART_ACCEL = 0, 1, 2
PART_NAMES = ("pose", "twist", "acceleration")
# Why a row is never fused (``Measurements.drop``): the row stays so that the drop is counted.
DROP_NONE, DROP_NON_FINITE = 0, 1
BLOCK_OFFSET = (0, 6, 12)  # where each part's covariance block sits in the state


@dataclass(frozen=True, eq=False)
class Measurements:
    t_ns: np.ndarray  # (m,) int64, header stamp on the common clock: orders the fusion
    log_ns: np.ndarray  # (m,) int64, arrival (log) time: orders the timer emulation
    sensor: np.ndarray  # (m,) int64, index into EkfConfig.sensors
    part: np.ndarray  # (m,) int64, PART_POSE / PART_TWIST / PART_ACCEL
    seq: np.ndarray  # (m,) int64, message number within its topic
    z: np.ndarray  # (m, 15) measured values in state order (only masked entries matter)
    mask: np.ndarray  # (m, 15) bool update vector
    block: np.ndarray  # (m, 6, 6) covariance of the part's block (accel: top-left 3 x 3)
    two_d: np.ndarray  # (m,) bool: add the two_d_mode pseudo-measurement variances
    threshold2: np.ndarray  # (m,) squared Mahalanobis threshold (inf: never reject)
    lever: np.ndarray  # (m, 3) sensor position in base_link: v += lever x w_state (twist parts)
    gravity_from_state: np.ndarray  # (m,) bool: subtract R(state)^T g from the acceleration
    drop: np.ndarray  # (m,) int8: DROP_NONE, or why the row is left out of the schedule
    nonfinite: np.ndarray  # (m,) int64: measured elements left out because they (or their covariance) are NaN/inf

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @staticmethod
    def concat(parts: list[Measurements]) -> Measurements:
        parts = [p for p in parts if len(p)]
        if not parts:
            return empty()
        return Measurements(*(np.concatenate([getattr(p, f) for p in parts]) for f in FIELDS))

    def take(self, index: np.ndarray) -> Measurements:
        return Measurements(*(getattr(self, f)[index] for f in FIELDS))


FIELDS = (
    "t_ns",
    "log_ns",
    "sensor",
    "part",
    "seq",
    "z",
    "mask",
    "block",
    "two_d",
    "threshold2",
    "lever",
    "gravity_from_state",
    "drop",
    "nonfinite",
)


def empty() -> Measurements:
    return Measurements(
        np.zeros(0, np.int64),
        np.zeros(0, np.int64),
        np.zeros(0, np.int64),
        np.zeros(0, np.int64),
        np.zeros(0, np.int64),
        np.zeros((0, 15)),
        np.zeros((0, 15), bool),
        np.zeros((0, 6, 6)),
        np.zeros(0, bool),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros(0, bool),
        np.zeros(0, np.int8),
        np.zeros(0, np.int64),
    )


def full_covariance(block: np.ndarray, part: int, two_d: bool) -> np.ndarray:
    """The 15 x 15 measurement covariance of one row (zeros outside its block)."""
    R = np.zeros((15, 15))
    o = BLOCK_OFFSET[part]
    k = 3 if part == PART_ACCEL else 6
    R[o : o + k, o : o + k] = block[:k, :k]
    if two_d:
        for i in TWO_D_INDICES:
            R[i, i] = TWO_D_VARIANCE
    return R
