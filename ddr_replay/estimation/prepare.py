"""From a topic's records to robot_localization measurements (ros_filter.cpp's prepare* functions).

Vectorized over the messages of one topic. Frames come from static (or latest) transforms, as the
node's lookups fall back to the latest transform (docs/robot_localization.md section 3.3). Messages
whose stamp is older than the previous one on the same topic are dropped, as the node's callbacks
do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import ConfigError, EstimationError, TransformError
from ddr_replay.estimation.codes import EVENT_PREDICT
from ddr_replay.estimation.measurement import (
    BLOCK_OFFSET,
    DROP_NON_FINITE,
    DROP_NONE,
    PART_ACCEL,
    PART_POSE,
    PART_TWIST,
    Measurements,
)
from ddr_replay.estimation.state import (
    TWO_D_INDICES,
    TWO_D_VARIANCE,
    clean_quaternions,
    matrix_from_quaternion,
    normalize_angle,
    rotation_rpy,
    rotation_rpy_many,
    rpy_from_matrix,
)
from ddr_replay.scenario.ekf_config import EkfConfig, SensorConfig
from ddr_replay.transforms import TransformBuffer

if TYPE_CHECKING:
    from ddr_replay.estimation.engine_common import ProcessInputs
    from ddr_replay.estimation.schedule import Schedule

MASK_EPS = 1e-6  # a rotated update-vector row counts as "on" from this norm


class Frames:
    """Static transforms the preparation needs, with the node's conventions. ``dynamic`` gives a
    buffer with the dynamic transforms too, asked for only when the static ones do not connect."""

    def __init__(
        self, tf: TransformBuffer, base_link: str, dynamic: Callable[[], TransformBuffer] | None = None
    ) -> None:
        self.tf = tf
        self.base_link = base_link
        self._dynamic = dynamic

    def lookup(self, target: str, source: str, why: str) -> tuple[np.ndarray, np.ndarray]:
        """(rotation 3 x 3, translation) of target <- source; identity for equal or empty frames."""
        target, source = target.lstrip("/"), source.lstrip("/")
        if not source or not target or source == target:
            return np.eye(3), np.zeros(3)
        try:
            try:
                t, q = self.tf.lookup(target, source)  # the latest transform, as the node falls back to
            except TransformError:
                if self._dynamic is None:
                    raise
                self.tf, self._dynamic = self._dynamic(), None
                t, q = self.tf.lookup(target, source)
        except TransformError as err:
            raise EstimationError(
                f"{why}: no transform from {source} to {target} in the log ({err}); "
                f'give it with `static_tfs` "{target} {source} X Y Z ROLL PITCH YAW"'
            ) from None
        return matrix_from_quaternion(np.asarray(q)[None])[0], np.asarray(t, float)


def _rotated_mask(R: np.ndarray, flags: tuple[bool, ...] | np.ndarray) -> np.ndarray:
    """rownorm(R diag(flags)) >= 1e-6: a rotated sensor can switch on extra axes."""
    on: np.ndarray = np.linalg.norm(R * np.asarray(flags, float)[None, :], axis=1) >= MASK_EPS
    return on


def _rot6(R: np.ndarray) -> np.ndarray:
    out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, 3:] = R
    return out


def _rot_vec(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Row vectors ``v`` rotated by ``R`` (v R^T), a non-finite component spoiling only the outputs it
    enters with a non-zero coefficient (0 * NaN would spoil them all): per element."""
    bad = ~np.isfinite(v)
    if not bad.any():
        rotated: np.ndarray = v @ R.T
        return rotated
    out: np.ndarray = np.where(bad, 0.0, v) @ R.T
    out[(bad.astype(float) @ (R != 0).T.astype(float)) > 0] = np.nan
    return out


def _rot_cov(R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """R C R^T of each covariance in ``C``, per element as ``_rot_vec``."""
    bad = ~np.isfinite(C)
    if not bad.any():
        rotated: np.ndarray = R @ C @ R.T
        return rotated
    A = (R != 0).astype(float)
    out: np.ndarray = R @ np.where(bad, 0.0, C) @ R.T
    out[(A @ bad.astype(float) @ A.T) > 0] = np.nan
    return out


def _override(cov: np.ndarray, sensor: SensorConfig, block: slice) -> np.ndarray:
    """The sensor's covariance policy applied to a (n, k, k) block of the message covariance."""
    o = sensor.covariance
    if o.mode == "scale":
        return cov * o.scale
    if o.mode == "fixed":
        diag = np.asarray(o.diagonal, float)[block]
        return np.broadcast_to(np.diag(diag), cov.shape).copy()
    return cov


def _check_covariance(cov: np.ndarray, sensor: SensorConfig, topic: str) -> None:
    if np.isnan(cov).all() and sensor.covariance.mode != "fixed":
        raise ConfigError(
            f"{sensor.display}: {topic} carries no covariance; give the sensor a fixed covariance "
            '(covariance = {mode = "fixed", ...} in a native config)'
        )


def _arrival_keep(series: rec.TimeSeries, newest_ns: int | None = None) -> np.ndarray:
    """Rows in arrival (log-time) order, without those stamped older than an earlier arrival: the
    node's callbacks drop a message older than the previous one on its topic (equal stamps pass).
    ``newest_ns``: the newest stamp that arrived before ``series`` (a windowed replay's history)."""
    order = np.argsort(series.log_ns, kind="stable")
    t = series.t_ns[order]
    if t.size == 0:
        return order
    keep = np.ones(t.size, bool)
    keep[1:] = t[1:] >= np.maximum.accumulate(t)[:-1]
    if newest_ns is not None:
        keep &= t >= newest_ns
    return order[keep]


def _base(n: int) -> dict:
    return {
        "z": np.zeros((n, 15)),
        "mask": np.zeros((n, 15), bool),
        "block": np.zeros((n, 6, 6)),
        "lever": np.zeros((n, 3)),
        "gravity_from_state": np.zeros(n, bool),
    }


def _drop_nonfinite(parts: dict, part: int, two_d: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per element, as robot_localization leaves out a NaN/inf measurement element: a measured
    element whose value, or an entry of its covariance row or column between measured elements, is
    not finite is unmasked. Returns (elements dropped per row, rows with no measured element left);
    the non-finite entries are then zeroed so that no engine ever sees them."""
    z, mask, block = parts["z"], parts["mask"], parts["block"]
    o, k = (0, 6, 12)[part], 3 if part == PART_ACCEL else 6
    pseudo = np.zeros(15, bool)
    if two_d:
        pseudo[list(TWO_D_INDICES)] = True  # forceTwoD's pseudo-measurements: never dropped
    used = mask | pseudo
    bad = mask & ~pseudo & ~np.isfinite(z)
    sub = block[:, :k, :k]
    bad_entry = ~np.isfinite(sub) & used[:, o : o + k, None] & used[:, None, o : o + k]
    if bad_entry.any():
        bad[:, o : o + k] |= (bad_entry.any(axis=2) | bad_entry.any(axis=1)) & ~pseudo[o : o + k]
    bad &= mask
    dropped = bad.sum(axis=1)
    mask &= ~bad
    void = (dropped > 0) & ~(mask & ~pseudo).any(axis=1)
    np.copyto(z, 0.0, where=~np.isfinite(z))
    np.copyto(sub, 0.0, where=~np.isfinite(sub))
    return dropped.astype(np.int64), void


def _finish(
    series: rec.TimeSeries, idx: np.ndarray, sensor_index: int, part: int, threshold: float, parts: dict, two_d: bool
) -> Measurements:
    n = idx.size
    nonfinite, void = _drop_nonfinite(parts, part, two_d)
    if two_d:
        for i in TWO_D_INDICES:
            parts["z"][:, i] = 0.0
            parts["mask"][:, i] = True
    drop = np.where(void, DROP_NON_FINITE, DROP_NONE).astype(np.int8)  # counted, never fused
    return Measurements(
        t_ns=series.t_ns[idx],
        log_ns=series.log_ns[idx],
        sensor=np.full(n, sensor_index, np.int64),
        part=np.full(n, part, np.int64),
        seq=idx.astype(np.int64),
        z=parts["z"],
        mask=parts["mask"],
        block=parts["block"],
        two_d=np.full(n, two_d),
        threshold2=np.full(n, threshold * threshold),
        lever=parts["lever"],
        gravity_from_state=parts["gravity_from_state"],
        drop=drop,
        nonfinite=nonfinite,
    )


def _apply_two_d_block(block: np.ndarray, part: int, two_d: bool) -> np.ndarray:
    """forceTwoD's diagonal variances inside the part's own block (off-diagonals stay)."""
    if not two_d:
        return block
    offset = (0, 6, 12)[part]
    for i in TWO_D_INDICES:
        j = i - offset
        if 0 <= j < (3 if part == PART_ACCEL else 6):
            block[:, j, j] = TWO_D_VARIANCE
    return block


# -- pose ---------------------------------------------------------------------------------------------
def _pose_matrices(position: np.ndarray, orientation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return matrix_from_quaternion(clean_quaternions(orientation)), np.asarray(position, float)


def prepare_pose(
    series: rec.TimeSeries,
    position: np.ndarray,
    orientation: np.ndarray,
    covariance: np.ndarray,
    sensor: SensorConfig,
    sensor_index: int,
    cfg: EkfConfig,
    frames: Frames,
    *,
    imu: bool = False,
    extra_flags: np.ndarray | None = None,
    child_frame: np.ndarray | None = None,
) -> Measurements:
    """preparePose for one topic: absolute, relative or differential."""
    uv = np.asarray(sensor.update_vector, bool)
    keep = _arrival_keep(series)
    R_msg, t_msg = _pose_matrices(position[keep], orientation[keep])
    C = _override(np.asarray(covariance[keep], float), sensor, slice(0, 6))  # NaN/inf: dropped in _finish
    frame = series.frame_id[keep[0]] if keep.size else ""
    threshold = sensor.pose_rejection_threshold
    what = f"{sensor.display} ({series.topic})"

    if imu:
        # Orientation of an IMU: offset by the mounting and rotated by its yaw only
        # (docs/robot_localization.md 3.3 step 5).
        R_bi, _t = frames.lookup(cfg.base_link_frame, frame, what)
        r0, p0, y0 = rpy_from_matrix(R_bi[None])[0]
        rpy = rpy_from_matrix(R_msg)
        v = np.stack(
            [normalize_angle(rpy[:, 0] - r0), normalize_angle(rpy[:, 1] - p0), normalize_angle(rpy[:, 2] - y0)], axis=1
        )
        Rz = rotation_rpy(0.0, 0.0, y0)
        v = v @ Rz.T
        R_msg = rotation_rpy_many(v)
        t_msg = np.zeros_like(t_msg)
        R_target, t_target = Rz, np.zeros(3)
        transform_R, transform_t = np.eye(3), np.zeros(3)  # the target transform becomes identity
    else:
        source = frame
        R_target, t_target = frames.lookup(cfg.world, source, what)
        transform_R, transform_t = R_target, t_target
        if sensor.pose_use_child_frame and child_frame is not None and keep.size:
            child = child_frame[keep[0]]
            R_src, t_src = frames.lookup(child, cfg.base_link_frame, what)  # base_link in the child frame
            rot_s = _rot6(R_src)
            C = rot_s.T @ C @ rot_s  # C = Rot6s^T C Rot6s
            t_msg = t_msg + R_msg @ t_src
            R_msg = R_msg @ R_src

    if sensor.differential:
        return _differential(
            series, keep, R_msg, t_msg, C, R_target, sensor, sensor_index, cfg, frames, imu=imu, threshold=threshold
        )

    mask = np.zeros(15, bool)
    mask[0:3] = _rotated_mask(R_target, uv[0:3])
    mask[3:6] = _rotated_mask(R_target, uv[3:6])
    if extra_flags is not None:
        mask[12:15] = extra_flags
    rot6 = _rot6(R_target)
    C = _rot_cov(rot6, C)
    if sensor.relative and keep.size:
        R0, t0 = R_msg[0], t_msg[0]
        t_msg = (t_msg - t0) @ R0  # R0^T (t - t0), row vectors
        R_msg = R0.T @ R_msg
    R_world = transform_R @ R_msg
    t_world = _rot_vec(t_msg, transform_R) + transform_t
    parts = _base(keep.size)
    parts["z"][:, 0:3] = t_world
    parts["z"][:, 3:6] = rpy_from_matrix(R_world) if keep.size else np.zeros((0, 3))
    parts["mask"][:] = mask
    parts["block"] = _apply_two_d_block(C, PART_POSE, cfg.two_d_mode)
    return _finish(series, keep, sensor_index, PART_POSE, threshold, parts, cfg.two_d_mode)


def _differential(
    series: rec.TimeSeries,
    keep: np.ndarray,
    R_msg: np.ndarray,
    t_msg: np.ndarray,
    C: np.ndarray,
    R_target: np.ndarray,
    sensor: SensorConfig,
    sensor_index: int,
    cfg: EkfConfig,
    frames: Frames,
    *,
    imu: bool,
    threshold: float,
) -> Measurements:
    """Differential pose: consecutive poses of the topic become a body-frame velocity
    (docs/robot_localization.md 3.3 step 7)."""
    uv = np.asarray(sensor.update_vector, bool)
    if keep.size < 2:
        return _finish(series, keep[:0], sensor_index, PART_TWIST, threshold, _base(0), cfg.two_d_mode)
    # In differential non-IMU mode the source frame is the target frame: the transform is identity.
    R_rot = R_target if imu else np.eye(3)
    cur = slice(1, None)
    prev = slice(None, -1)
    R_delta = np.swapaxes(R_msg[prev], 1, 2) @ R_msg[cur]  # R_prev^T R_cur
    t_delta = (np.swapaxes(R_msg[prev], 1, 2) @ (t_msg[cur] - t_msg[prev])[:, :, None])[:, :, 0]
    R_delta = R_rot @ R_delta @ R_rot.T
    t_delta = t_delta @ R_rot.T
    dt = (series.t_ns[keep[cur]] - series.t_ns[keep[prev]]) / 1e9
    with np.errstate(divide="ignore", invalid="ignore"):
        v_lin = t_delta / dt[:, None]
        v_ang = rpy_from_matrix(R_delta) / dt[:, None]
    rot6 = _rot6(R_rot)
    C_cur = rot6 @ C[cur] @ rot6.T
    C_prev = rot6 @ C[prev] @ rot6.T
    twist_cov = (C_cur + C_prev) * dt[:, None, None]  # times dt, as the node does (issues #356, #881)
    mask6 = np.concatenate([_rotated_mask(R_rot, uv[0:3]), _rotated_mask(R_rot, uv[3:6])])
    idx = keep[cur]
    # ... then prepareTwist with the twist in the source frame, which is base_link here.
    return _twist_common(
        series,
        idx,
        v_lin,
        v_ang,
        twist_cov,
        mask6,
        np.eye(3),
        np.zeros(3),
        sensor,
        sensor_index,
        cfg,
        threshold,
        extra_flags=None,
    )


# -- twist --------------------------------------------------------------------------------------------
def _twist_common(
    series: rec.TimeSeries,
    idx: np.ndarray,
    linear: np.ndarray,
    angular: np.ndarray,
    cov: np.ndarray,
    flags6: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    sensor: SensorConfig,
    sensor_index: int,
    cfg: EkfConfig,
    threshold: float,
    *,
    extra_flags: np.ndarray | None,
) -> Measurements:
    parts = _base(idx.size)
    parts["z"][:, 6:9] = _rot_vec(linear, R)
    parts["z"][:, 9:12] = _rot_vec(angular, R)
    parts["mask"][:, 6:9] = _rotated_mask(R, flags6[0:3])
    parts["mask"][:, 9:12] = _rotated_mask(R, flags6[3:6])
    if extra_flags is not None:
        parts["mask"][:, 12:15] = extra_flags
    rot6 = _rot6(R)
    parts["block"] = _apply_two_d_block(_rot_cov(rot6, cov), PART_TWIST, cfg.two_d_mode)
    parts["lever"][:] = t
    return _finish(series, idx, sensor_index, PART_TWIST, threshold, parts, cfg.two_d_mode)


def prepare_twist(
    series: rec.TimeSeries,
    linear: np.ndarray,
    angular: np.ndarray,
    covariance: np.ndarray,
    frame_ids: np.ndarray,
    sensor: SensorConfig,
    sensor_index: int,
    cfg: EkfConfig,
    frames: Frames,
    *,
    threshold: float,
    flags6: np.ndarray,
    extra_flags: np.ndarray | None,
) -> Measurements:
    """prepareTwist: into base_link, with the lever arm of the sensor's offset
    (docs/robot_localization.md 3.4)."""
    keep = _arrival_keep(series)
    frame = (frame_ids[keep[0]] if keep.size else "") or cfg.base_link_frame
    R, t = frames.lookup(cfg.base_link_frame, frame, f"{sensor.display} ({series.topic})")
    cov = _override(np.asarray(covariance[keep], float), sensor, slice(6, 12))
    return _twist_common(
        series,
        keep,
        linear[keep],
        angular[keep],
        cov,
        flags6,
        R,
        t,
        sensor,
        sensor_index,
        cfg,
        threshold,
        extra_flags=extra_flags,
    )


# -- IMU ----------------------------------------------------------------------------------------------
def _not_provided(cov: np.ndarray) -> np.ndarray:
    """REP 145: covariance[0] == -1 means the field is not provided."""
    return np.abs(cov[:, 0, 0] + 1.0) < 1e-9


def _in_series(m: Measurements, rows: np.ndarray) -> Measurements:
    """``m`` prepared from the rows ``rows`` of a series, its ``seq`` made the row in that series (the
    windowed replay keeps the rows of a chunk by it)."""
    if rows.size and rows[-1] == rows.size - 1:
        return m  # every row
    return dataclasses.replace(m, seq=rows[m.seq].astype(np.int64))


def _rows(series: rec.ImuSamples, mask: np.ndarray) -> rec.ImuSamples:
    """The rows of ``mask``: the series itself where that is all of them (preparation indexes, and so
    copies, what it uses; a copy of every field of every message first is time for nothing)."""
    return series if bool(mask.all()) else series.select(mask)


def prepare_imu(
    series: rec.ImuSamples, sensor: SensorConfig, sensor_index: int, cfg: EkfConfig, frames: Frames
) -> list[Measurements]:
    uv = np.asarray(sensor.update_vector, bool)
    out: list[Measurements] = []
    what = f"{sensor.display} ({series.topic})"
    frame = series.frame_id[0] if len(series) else ""
    R_bi, _t = frames.lookup(cfg.base_link_frame, frame, what)
    no_orientation = _not_provided(series.orientation_covariance)

    if uv[3:6].any():
        part = _rows(series, ~no_orientation)
        cov6 = np.zeros((len(part), 6, 6))
        cov6[:, 3:, 3:] = part.orientation_covariance
        orientation_only = dataclasses.replace(sensor, update_vector=tuple(uv[0:6]) + (False,) * 9)
        pose = prepare_pose(
            part,
            np.zeros((len(part), 3)),
            part.orientation,
            cov6,
            orientation_only,
            sensor_index,
            cfg,
            frames,
            imu=True,
        )
        out.append(_in_series(pose, np.flatnonzero(~no_orientation)))

    if uv[9:12].any():
        gyro = ~_not_provided(series.angular_velocity_covariance)
        part = _rows(series, gyro)
        cov6 = np.zeros((len(part), 6, 6))
        cov6[:, 3:, 3:] = part.angular_velocity_covariance
        flags6 = np.concatenate([[False, False, False], uv[9:12]])
        twist = prepare_twist(
            part,
            np.zeros((len(part), 3)),
            part.angular_velocity,
            cov6,
            part.frame_id,
            sensor,
            sensor_index,
            cfg,
            frames,
            threshold=sensor.twist_rejection_threshold,
            flags6=flags6,
            extra_flags=None,
        )
        out.append(_in_series(twist, np.flatnonzero(gyro)))

    if uv[12:15].any():
        ok = ~_not_provided(series.linear_acceleration_covariance)
        part = _rows(series, ok)
        keep = _arrival_keep(part)
        a = part.linear_acceleration[keep].copy()
        gravity_from_state = np.zeros(keep.size, bool)
        if sensor.remove_gravitational_acceleration:
            g = np.array([0.0, 0.0, cfg.gravitational_acceleration])
            has_q = ~no_orientation[ok][keep]
            Rq = matrix_from_quaternion(clean_quaternions(part.orientation[keep]))
            # relative: R_t^-1 R(q)^-1 g; else R(q)^-1 g, in the IMU frame
            g_s = (np.swapaxes(Rq, 1, 2) @ g) @ R_bi if sensor.relative else np.swapaxes(Rq, 1, 2) @ g
            a[has_q] -= g_s[has_q]  # in the IMU frame, before rotating (docs/robot_localization.md 3.5)
            gravity_from_state = ~has_q  # no orientation: the engine removes R(state)^T g
        cov = _override(part.linear_acceleration_covariance[keep].copy(), sensor, slice(12, 15))
        parts = _base(keep.size)
        parts["z"][:, 12:15] = _rot_vec(a, R_bi)
        parts["mask"][:, 12:15] = _rotated_mask(R_bi, uv[12:15])
        block = np.zeros((keep.size, 6, 6))
        block[:, :3, :3] = _rot_cov(R_bi, cov)
        parts["block"] = _apply_two_d_block(block, PART_ACCEL, cfg.two_d_mode)
        parts["gravity_from_state"] = gravity_from_state
        accel = _finish(
            part, keep, sensor_index, PART_ACCEL, sensor.linear_acceleration_rejection_threshold, parts, cfg.two_d_mode
        )
        out.append(_in_series(accel, np.flatnonzero(ok)))
    return out


# -- covariance markers ------------------------------------------------------------------------------
IMU_PARTS = (
    ("orientation", slice(3, 6)),
    ("angular_velocity", slice(9, 12)),
    ("linear_acceleration", slice(12, 15)),
)


def _negative_rows(cov: np.ndarray, flags: np.ndarray) -> int:
    """Messages with a negative variance on the diagonal of a fused axis of ``cov`` (n, k, k)."""
    if not len(cov) or not flags.any():
        return 0
    diag = np.diagonal(np.asarray(cov, float), axis1=1, axis2=2)[:, flags]
    return int(np.count_nonzero((diag < 0).any(axis=1)))


def covariance_counts(series: rec.TimeSeries, sensor: SensorConfig) -> dict[tuple[str, str], int]:
    """Messages of ``series`` whose covariance is marked or malformed, per (reason, field) of the parts
    ``sensor`` fuses: ("not_provided", part) an IMU part whose covariance[0] is -1 (REP 145: the part
    is left out, ``prepare_imu``), ("negative_variance", field) a negative diagonal variance on a
    fused axis (the engines' updates take its absolute value, at least 1e-9, as robot_localization's
    ekf.cpp does; in the measurement that initializes the filter it is replaced, see
    ``initial_variance_fix``; a fixed covariance replaces the message's and is not counted). Counted over every
    message the topic delivered, so that the whole-log and the windowed replays count alike."""
    uv = np.asarray(sensor.update_vector, bool)
    out: dict[tuple[str, str], int] = {}

    def put(key: tuple[str, str], n: int) -> None:
        if n:
            out[key] = out.get(key, 0) + n

    # ("zero_quaternion", "orientation"): an all-zero quaternion where roll, pitch or yaw is fused, which
    # preparePose takes as identity and diagnoses ("invalid orientation quaternion ... Correcting")
    orientation = getattr(series, "orientation", None)
    if uv[3:6].any() and orientation is not None and len(orientation):
        zero = ~np.any(orientation != 0, axis=1)
        if isinstance(series, rec.ImuSamples) and len(series.orientation_covariance):
            zero &= ~_not_provided(series.orientation_covariance)  # REP 145: no orientation, as said
        put(("zero_quaternion", "orientation"), int(np.count_nonzero(zero)))
    fixed = sensor.covariance.mode == "fixed"
    if sensor.kind == "imu" and isinstance(series, rec.ImuSamples):
        for name, block in IMU_PARTS:
            if not uv[block].any():
                continue
            cov = getattr(series, f"{name}_covariance")
            absent = _not_provided(cov) if len(cov) else np.zeros(0, bool)
            put(("not_provided", name), int(absent.sum()))
            if not fixed:
                put(("negative_variance", name), _negative_rows(cov[~absent], uv[block]))
        return out
    if fixed:
        return out
    accel = uv[12:15].any()
    if isinstance(series, rec.OdometrySamples):
        if sensor.kind in ("odom", "pose") and (uv[0:6].any() or (sensor.kind == "odom" and accel)):
            put(("negative_variance", "pose"), _negative_rows(series.pose_covariance, uv[0:6]))
        if sensor.kind in ("odom", "twist") and (uv[6:12].any() or accel):
            put(("negative_variance", "twist"), _negative_rows(series.twist_covariance, uv[6:12]))
    elif isinstance(series, rec.PoseSamples) and uv[0:6].any():
        put(("negative_variance", "pose"), _negative_rows(series.covariance, uv[0:6]))
    elif isinstance(series, rec.TwistSamples) and uv[6:12].any():
        put(("negative_variance", "twist"), _negative_rows(series.covariance, uv[6:12]))
    return out


INITIAL_NEGATIVE = "initial_negative_variance"  # the covariance-count reason of initial_variance_fix


def initial_variance_fix(
    meas: Measurements, schedule: Schedule, inputs: ProcessInputs
) -> tuple[Measurements, dict[int, dict[tuple[str, str], int]]]:
    """The first measurement initializes the filter: its values and covariance are copied into the
    state and P. robot_localization copies a negative variance as it is, which makes P indefinite;
    here that element takes the configured initial_estimate_covariance (``inputs.P0``'s diagonal),
    its covariances with the others zeroed, in the measurements both engines read, so that they stay
    identical. Returns the measurements (a copy when changed) and the count to report, as
    {sensor index: {(INITIAL_NEGATIVE, "x, yaw"): 1}} naming the state elements replaced."""
    from ddr_replay.estimation.state import STATE_NAMES

    if inputs.initialized or not len(schedule):
        return meas, {}
    events = np.flatnonzero(schedule.kind != EVENT_PREDICT)
    if not len(events):
        return meas, {}
    j = int(schedule.index[events[0]])
    part = int(meas.part[j])
    o, k = BLOCK_OFFSET[part], 3 if part == PART_ACCEL else 6
    block = meas.block[j]
    negative = [
        i
        for i in range(k)
        if meas.mask[j, o + i] and block[i, i] < 0 and not (meas.two_d[j] and o + i in TWO_D_INDICES)
    ]
    if not negative:
        return meas, {}
    fixed = meas.block.copy()
    for i in negative:
        fixed[j, i, :k] = 0.0
        fixed[j, :k, i] = 0.0
        fixed[j, i, i] = float(inputs.P0[o + i, o + i])
    names = ", ".join(STATE_NAMES[o + i] for i in negative)
    return dataclasses.replace(meas, block=fixed), {int(meas.sensor[j]): {(INITIAL_NEGATIVE, names): 1}}


# -- dispatch -----------------------------------------------------------------------------------------
def prepare_sensor(
    series: rec.TimeSeries, sensor: SensorConfig, sensor_index: int, cfg: EkfConfig, frames: Frames
) -> list[Measurements]:
    """All measurement parts of one input topic."""
    uv = np.asarray(sensor.update_vector, bool)
    # odom/twist do not clear the acceleration flags (docs/robot_localization.md 3.1)
    accel_flags = uv[12:15] if uv[12:15].any() else None
    kind = sensor.kind
    if kind == "imu":
        if not isinstance(series, rec.ImuSamples):
            raise ConfigError(f"{sensor.display}: {series.topic} is {series.msgtype}, imu inputs take sensor_msgs/Imu")
        return prepare_imu(series, sensor, sensor_index, cfg, frames)
    out: list[Measurements] = []
    if kind in ("odom", "pose"):
        if isinstance(series, rec.OdometrySamples):
            pos, ori, cov, child = series.position, series.orientation, series.pose_covariance, series.child_frame_id
        elif isinstance(series, rec.PoseSamples) and kind == "pose":
            pos, ori, cov, child = series.position, series.orientation, series.covariance, None
            _check_covariance(cov, sensor, series.topic)
        else:
            raise ConfigError(f"{sensor.display}: {series.topic} is {series.msgtype}, which a {kind} input cannot take")
        if uv[0:6].any() or (kind == "odom" and accel_flags is not None):
            out.append(
                prepare_pose(
                    series,
                    pos,
                    ori,
                    cov,
                    sensor,
                    sensor_index,
                    cfg,
                    frames,
                    extra_flags=accel_flags if kind == "odom" else None,
                    child_frame=child,
                )
            )
    if kind in ("odom", "twist"):
        if isinstance(series, rec.OdometrySamples):
            lin, ang, cov, frames_ids = (
                series.linear_velocity,
                series.angular_velocity,
                series.twist_covariance,
                series.child_frame_id,
            )
        elif isinstance(series, rec.TwistSamples) and kind == "twist":
            lin, ang, cov, frames_ids = series.linear, series.angular, series.covariance, series.frame_id
            _check_covariance(cov, sensor, series.topic)
        else:
            raise ConfigError(f"{sensor.display}: {series.topic} is {series.msgtype}, which a {kind} input cannot take")
        if uv[6:12].any() or accel_flags is not None:
            out.append(
                prepare_twist(
                    series,
                    lin,
                    ang,
                    cov,
                    frames_ids,
                    sensor,
                    sensor_index,
                    cfg,
                    frames,
                    threshold=sensor.twist_rejection_threshold,
                    flags6=uv[6:12],
                    extra_flags=accel_flags,
                )
            )
    return out
