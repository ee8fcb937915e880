"""What the views, the metrics and the controller re-simulation use of each sensor topic, in a few
columns: the poses and velocities of odometry and pose topics, the rates of an IMU, the velocity
commands. Gathered window by window in a windowed run (``add``), or taken from whole reads of the
log on first use."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ddr_replay import records as rec


@dataclass(frozen=True)
class PoseTrack:
    topic: str
    msgtype: str
    t_ns: np.ndarray
    log_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    v: np.ndarray | None = None  # Odometry only: forward speed and yaw rate
    omega: np.ndarray | None = None
    twist_variance: np.ndarray | None = None  # (n, 2) the variances of v and omega

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


@dataclass(frozen=True)
class ImuTrack:
    topic: str
    t_ns: np.ndarray
    angular_velocity: np.ndarray  # (n, 3) float32
    linear_acceleration: np.ndarray  # (n, 3) float32


@dataclass(frozen=True)
class CommandTrack:
    """Velocity commands (/cmd_vel): forward speed and yaw rate, ordered by ``t_ns`` (the header
    stamp where there is one, else the log time)."""

    topic: str
    t_ns: np.ndarray
    log_ns: np.ndarray
    v: np.ndarray
    omega: np.ndarray

    def by_arrival(self) -> tuple[np.ndarray, np.ndarray]:
        """(log times, (n, 2) v and omega) in arrival order: what the controller re-simulation ticks on."""
        order = np.argsort(self.log_ns, kind="stable")
        return self.log_ns[order], np.column_stack([self.v, self.omega])[order]


def track_of(series: rec.TimeSeries) -> PoseTrack | ImuTrack | CommandTrack | None:
    """The track of a decoded series (None for types without poses, rates or commands)."""
    if isinstance(series, rec.TwistSamples):
        return CommandTrack(
            series.topic, series.t_ns, series.log_ns, series.linear[:, 0].copy(), series.angular[:, 2].copy()
        )
    if isinstance(series, rec.OdometrySamples | rec.PoseSamples):
        p = series.position
        v: np.ndarray | None = None
        omega: np.ndarray | None = None
        twist_variance: np.ndarray | None = None
        if isinstance(series, rec.OdometrySamples):
            v = series.linear_velocity[:, 0].copy()
            omega = series.angular_velocity[:, 2].copy()
            twist_variance = series.twist_covariance[:, [0, 5], [0, 5]]
        return PoseTrack(
            topic=series.topic,
            msgtype=series.msgtype,
            t_ns=series.t_ns,
            log_ns=series.log_ns,
            x=p[:, 0].copy(),
            y=p[:, 1].copy(),
            z=p[:, 2].copy(),
            yaw=np.asarray(series.yaw_rad),
            v=v,
            omega=omega,
            twist_variance=twist_variance,
        )
    if isinstance(series, rec.ImuSamples):  # for the views only: float32 is plenty
        return ImuTrack(
            series.topic,
            series.t_ns,
            series.angular_velocity.astype(np.float32),
            series.linear_acceleration.astype(np.float32),
        )
    return None


def _concat(parts: list):
    first = parts[0]
    if len(parts) == 1:
        return first
    fields = {
        k: (np.concatenate([getattr(p, k) for p in parts]) if isinstance(v, np.ndarray) else v)
        for k, v in vars(first).items()
    }
    return type(first)(**fields)


def source_track(role: str, role_map, tracks: Tracks, ekf_run=None):
    """(topic, track) of an odometry role, or None: the log's topic, or, for lidar_odom where the log
    has none, the lidar odometry the EKF run derived from the scans and fused (``derived_series``)."""
    derived = getattr(ekf_run, "derived_series", None) or {}
    topic = role_map.get(role)
    if topic is None and role == "lidar_odom" and derived:
        topic = next(iter(derived))
    if topic is None:
        return None
    return topic, (track_of(derived[topic]) if topic in derived else tracks.get(topic))


class Tracks:
    """The tracks of ``topics``: from ``add``-ed windows when any was added, else read from ``log``."""

    def __init__(self, log, topics: Sequence[str | None]) -> None:
        self.log = log
        self._parts: dict[str, list] = {t: [] for t in dict.fromkeys(topics) if t is not None}
        self._windowed = False
        self._done: dict[str, PoseTrack | ImuTrack | CommandTrack | None] = {}

    @property
    def topics(self) -> list[str]:
        return list(self._parts)

    def add(self, window: dict[str, rec.TimeSeries]) -> None:
        self._windowed = True
        for topic, parts in self._parts.items():
            series = window.get(topic)
            if series is not None and len(series):
                track = track_of(series)
                if track is not None:
                    parts.append(track)

    def get(self, topic: str) -> PoseTrack | ImuTrack | CommandTrack | None:
        if topic not in self._done:
            if self._windowed and topic in self._parts:
                parts = self._parts[topic]
                self._done[topic] = _concat(parts) if parts else None
                parts.clear()
            else:
                self._done[topic] = track_of(self.log.read(topic))
        return self._done[topic]
