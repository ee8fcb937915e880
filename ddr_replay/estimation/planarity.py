"""Whether the fused inputs say the robot left the plane that two_d_mode keeps it on.

two_d_mode holds z, roll and pitch (and their rates) at 0, as robot_localization does: on a floor
that is right, on a ramp or a hill the fused state is the 3-D motion flattened onto the plane (its
path length is the 3-D one, its height is lost). The filter cannot tell; the inputs can: an IMU or a
pose source whose orientation tilts, a pose source whose height changes (an IMU's tilt is measured
against gravity; a visual odometry's may be its drift, so the note states what the inputs say and
leaves the verdict to the user). ``Tilt`` gathers that over the fused series (window by window, or
all at once) and says so in one note.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ddr_replay import records as rec

if TYPE_CHECKING:
    from ddr_replay.estimation.prepare import Frames

TILT_DEG = 5.0  # a floor's unevenness and the rocking of a robot on it stay well below this
TILTED_SHARE = 0.10  # ... for more than this share of the samples: a ramp, not a bump
CLIMB_M = 0.10  # a pose source's height range beyond this


def tilt_deg(orientation: np.ndarray, mount: np.ndarray | None = None) -> np.ndarray:
    """The angle between the body's z axis and the world's, in degrees, of (n, 4) quaternions
    (x, y, z, w) of the sensor's frame. ``mount``: the rotation base_link <- sensor frame (3 x 3), taken
    off first (an IMU mounted upside down reports 180 degrees on a flat floor); None: the sensor's frame
    is the body's."""
    from ddr_replay.estimation.state import matrix_from_quaternion

    q = np.asarray(orientation, float)
    norm = np.sqrt(np.einsum("ij,ij->i", q, q))
    q = q / np.where(norm > 0, norm, np.nan)[:, None]
    body_z = np.eye(3)[2] if mount is None else np.asarray(mount, float)[2, :]
    # world <- body = (world <- sensor)(sensor <- body); its z-z element is the tilt's cosine
    c = np.einsum("nj,j->n", matrix_from_quaternion(q)[:, 2, :], body_z)
    return np.asarray(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _orientation(series: rec.TimeSeries) -> np.ndarray | None:
    """The orientations a series carries, or None (an IMU that reports none: covariance[0] = -1)."""
    if isinstance(series, rec.ImuSamples):
        given = series.orientation_covariance.reshape(len(series), -1)[:, 0] != -1
        q = series.orientation[given]
    elif isinstance(series, rec.OdometrySamples | rec.PoseSamples):
        q = series.orientation
    else:
        return None
    q = q[np.isfinite(q).all(axis=1) & (np.abs(q).sum(axis=1) > 0)]
    return q if len(q) else None


def _mount(series: rec.TimeSeries, frames: Frames) -> tuple[np.ndarray | None, bool]:
    """(rotation base_link <- the frame the series' orientation is of, or None for base_link itself;
    whether it is known)."""
    from ddr_replay.errors import DdrReplayError

    names = series.frame_id if isinstance(series, rec.ImuSamples) else getattr(series, "child_frame_id", None)
    frame = str(names[0]).lstrip("/") if names is not None and len(names) else ""
    if not frame or frame == frames.base_link.lstrip("/"):
        return None, True
    try:
        R, _t = frames.lookup(frames.base_link, frame, "planarity")
    except DdrReplayError:
        return None, False
    return R, True


class Tilt:
    """``add`` each fused series (or each window's), then ``note``."""

    def __init__(self) -> None:
        self.samples: dict[str, list[int]] = {}  # topic -> [samples, tilted beyond TILT_DEG]
        self.worst: dict[str, float] = {}  # topic -> largest tilt, degrees
        self.heights: dict[str, tuple[float, float]] = {}  # pose topic -> (lowest, highest) z
        self.imus: set[str] = set()  # the topics that are IMUs (their tilt is against gravity)
        self._mounts: dict[str, tuple[np.ndarray | None, bool]] = {}  # topic -> _mount's: static, once

    def add(self, topic: str, series: rec.TimeSeries, frames: Frames | None = None) -> None:
        """``frames``: the replay's ``Frames``, for the mounting of the sensor's frame (an IMU's frame_id,
        an odometry's child frame) on base_link; where it is not known the orientation is not judged."""
        if isinstance(series, rec.ImuSamples):
            self.imus.add(topic)
        q = _orientation(series)
        mount = None
        if q is not None and frames is not None:
            if topic not in self._mounts:
                self._mounts[topic] = _mount(series, frames)
            mount, known = self._mounts[topic]
            q = q if known else None
        if q is not None:
            t = tilt_deg(q, mount)
            t = t[np.isfinite(t)]
            if t.size:
                n = self.samples.setdefault(topic, [0, 0])
                n[0] += int(t.size)
                n[1] += int((t > TILT_DEG).sum())
                self.worst[topic] = max(self.worst.get(topic, 0.0), float(t.max()))
        if isinstance(series, rec.OdometrySamples | rec.PoseSamples) and len(series):
            z = series.position[:, 2]
            z = z[np.isfinite(z)]
            if z.size:
                lo, hi = self.heights.get(topic, (math.inf, -math.inf))
                self.heights[topic] = (min(lo, float(z.min())), max(hi, float(z.max())))

    def note(self) -> str | None:
        """One note naming what left the plane, or None."""
        seen, odometry = [], False
        for topic, (n, tilted) in sorted(self.samples.items()):
            if n and tilted / n > TILTED_SHARE:
                odometry |= topic not in self.imus
                seen.append(
                    f"{topic} tilts more than {TILT_DEG:g} deg in {tilted / n:.0%} of its samples "
                    f"(up to {self.worst[topic]:.1f} deg)"
                )
        for topic, (lo, hi) in sorted(self.heights.items()):
            if hi - lo > CLIMB_M:
                odometry = True
                seen.append(f"{topic} changes height by {hi - lo:.2f} m")
        if not seen:
            return None
        return (
            "two_d_mode keeps the fused state on a plane (z, roll, pitch held at 0), but its inputs leave it: "
            + "; ".join(seen)
            + ". Where the robot did (a ramp, a slope), the fused path is its 3-D motion flattened: set "
            "two_d_mode false and fuse the orientation to follow it"
            + (
                " (an odometry's tilt or height may also be its drift, or its frame's tilt; an IMU's tilt is against"
                " gravity)"
                if odometry
                else ""
            )
        )
