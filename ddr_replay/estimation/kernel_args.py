"""The fast kernel's arguments (``_fast_kernel.kernel``), apart from the kernel so that they are built
without importing numba: named tuples of C-contiguous arrays and scalars, one compiled signature."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Events(NamedTuple):
    """The schedule, one entry per event (``estimation.schedule.Schedule``), with its commands."""

    kind: np.ndarray  # (e,) EVENT_MEASUREMENT or EVENT_PREDICT
    row: np.ndarray  # (e,) measurement row, -1 for a prediction
    t_ns: np.ndarray  # (e,)
    output: np.ndarray  # (e,) bool: the node publishes after this event
    command: np.ndarray  # (e, 6) the command in force (use_control)


class Rows(NamedTuple):
    """The measurement rows (``estimation.measurement.Measurements``), C-contiguous."""

    z: np.ndarray  # (m, 15)
    mask: np.ndarray  # (m, 15) bool
    block: np.ndarray  # (m, 6, 6) the part's covariance block
    part: np.ndarray  # (m,) 0 pose, 1 twist, 2 acceleration
    two_d: np.ndarray  # (m,) bool
    threshold2: np.ndarray  # (m,) squared Mahalanobis gate
    lever: np.ndarray  # (m, 3)
    gravity_from_state: np.ndarray  # (m,) bool


class Model(NamedTuple):
    """The process model: noise, its velocity scaling, gravity, and two_d_mode's fixed states."""

    Q: np.ndarray  # (15, 15)
    dynamic_q: bool
    gravity: float
    two_d_idx: np.ndarray
    two_d_var: float


class Control(NamedTuple):
    """use_control: which axes it drives and their acceleration limits and gains (6 each)."""

    enabled: bool
    axes: np.ndarray  # (6,) bool
    acc_lim: np.ndarray
    acc_gain: np.ndarray
    dec_lim: np.ndarray
    dec_gain: np.ndarray


class Outputs(NamedTuple):
    """Where the kernel writes (``engine_common.EngineResult``'s arrays)."""

    t_ns: np.ndarray
    x: np.ndarray
    p_diag: np.ndarray
    output_event: np.ndarray
    pose_cov: np.ndarray
    twist_cov: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    innovation: np.ndarray
    logdet_s: np.ndarray
