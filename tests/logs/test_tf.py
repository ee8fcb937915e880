"""Transform lookups against closed-form compositions (tf2 conventions)."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import geometry
from ddr_replay.errors import TransformError
from ddr_replay.logs import TransformBuffer
from ddr_replay.records import TransformSamples


def samples(rows):
    """rows: (t_ns, parent, child, translation, yaw, static)"""
    return TransformSamples(
        topic="/tf",
        msgtype="tf2_msgs/msg/TFMessage",
        time_source="header",
        t_ns=np.array([r[0] for r in rows], np.int64),
        header_ns=np.array([r[0] for r in rows], np.int64),
        log_ns=np.array([r[0] for r in rows], np.int64),
        frame_id=np.array([r[1] for r in rows], object),
        child_frame_id=np.array([r[2] for r in rows], object),
        translation=np.array([r[3] for r in rows], float),
        rotation=np.array([geometry.from_rpy(0, 0, r[4]) for r in rows]),
        is_static=np.array([r[5] for r in rows]),
    )


def test_chain_and_inverse():
    # odom -> base_link: at (1, 2) facing +90 deg; base_link -> laser: 0.2 m ahead, facing back.
    buf = TransformBuffer(
        samples(
            [
                (0, "odom", "base_link", (1.0, 2.0, 0.0), np.pi / 2, True),
                (0, "base_link", "laser", (0.2, 0.0, 0.3), np.pi, True),
            ]
        )
    )
    t, q = buf.lookup("odom", "laser")
    np.testing.assert_allclose(t, [1.0, 2.2, 0.3], atol=1e-12)  # 0.2 m along +y in odom
    assert geometry.yaw(q) == pytest.approx(-np.pi / 2)  # 90 + 180 = 270 deg
    # The inverse maps odom points into the laser frame: the odom origin seen from the laser.
    t_inv, q_inv = buf.lookup("laser", "odom")
    p = geometry.rotate(q_inv, np.zeros(3)) + t_inv
    back = geometry.rotate(q, p) + t
    np.testing.assert_allclose(back, [0, 0, 0], atol=1e-12)
    assert buf.parent("laser") == "base_link"


def test_siblings_through_common_parent():
    buf = TransformBuffer.from_static(
        [
            ("base_link", "imu_link", np.array([0.1, 0.0, 0.0]), geometry.from_rpy(0, 0, 0)),
            ("base_link", "camera", np.array([0.0, 0.1, 0.0]), geometry.from_rpy(0, 0, np.pi / 2)),
        ]
    )
    t, q = buf.lookup("imu_link", "camera")
    np.testing.assert_allclose(t, [-0.1, 0.1, 0.0], atol=1e-12)
    assert geometry.yaw(q) == pytest.approx(np.pi / 2)


def test_interpolation_and_no_extrapolation():
    buf = TransformBuffer(
        samples(
            [
                (1_000_000_000, "odom", "base_link", (0.0, 0.0, 0.0), 0.0, False),
                (2_000_000_000, "odom", "base_link", (1.0, 0.0, 0.0), 1.0, False),
            ]
        )
    )
    t, q = buf.lookup("odom", "base_link", np.array([1_250_000_000, 1_500_000_000]))
    np.testing.assert_allclose(t[:, 0], [0.25, 0.5])
    np.testing.assert_allclose(geometry.yaw(q), [0.25, 0.5])
    with pytest.raises(TransformError, match="not known at t = 3000000000"):
        buf.lookup("odom", "base_link", 3_000_000_000)


def test_unconnected_frames():
    buf = TransformBuffer.from_static([("a", "b", np.zeros(3), np.array([0, 0, 0, 1.0]))])
    with pytest.raises(TransformError, match="no transform between c and b"):
        buf.lookup("c", "b")
