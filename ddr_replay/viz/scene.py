"""What a view shows, as plain arrays (the pipeline fills it from a log, an EKF run, a re-simulation)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Path2D:
    t_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray | None = None
    yaw: np.ndarray | None = None


@dataclass
class Series:
    t_ns: np.ndarray
    values: np.ndarray  # (n,) or (n, k)
    names: tuple[str, ...] = ()  # one per column when (n, k)


@dataclass
class Scene:
    name: str
    start_ns: int  # origin of the "time" (duration) timeline: the log's first message
    controller_start_ns: int | None = None  # t = 0 of the controller, where there is one
    paths: dict[str, Path2D] = field(default_factory=dict)  # wheel_odom, lidar_odom, visual_odom, ground_truth, fused
    reference: Path2D | None = None
    covariance: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (t_ns, xy (k, 2), P_xy (k, 2, 2))
    rejected: list[tuple[int, float, float, str]] = field(default_factory=list)  # (t_ns, x, y, input)
    series: dict[str, Series] = field(default_factory=dict)  # entity path under the root -> series
    dropouts: dict[str, list[tuple[int, int]]] = field(default_factory=dict)  # topic -> gaps (start, end)
    labels: dict[str, str] = field(default_factory=dict)  # role -> topic, for the view's names

    def for_figures(self) -> Scene:
        """The part the static figures draw (the reference, three paths, the velocity errors)."""
        return Scene(
            self.name,
            self.start_ns,
            self.controller_start_ns,
            paths={k: v for k, v in self.paths.items() if k in ("ground_truth", "fused", "wheel_odom")},
            reference=self.reference,
            series={k: v for k, v in self.series.items() if k == "errors/velocity"},
            labels=dict(self.labels),
        )

    def origin(self) -> tuple[float, float]:
        """A local origin: positions are stored as float32, so large coordinates are shifted."""
        for p in [self.reference, *self.paths.values()]:
            if p is not None and p.x.size:
                return float(p.x[0]), float(p.y[0])
        return 0.0, 0.0


def gaps(t_ns: np.ndarray, nominal_period_s: float, factor: float = 3.0) -> list[tuple[int, int]]:
    """Intervals with no message for longer than ``factor`` nominal periods (a sensor dropout)."""
    if t_ns.size < 2:
        return []
    d = np.diff(t_ns)
    idx = np.flatnonzero(d > factor * nominal_period_s * 1e9)
    return [(int(t_ns[i]), int(t_ns[i + 1])) for i in idx]
