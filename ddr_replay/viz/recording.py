"""A Rerun recording (``.rrd``) of a replay, with its blueprint, written in batches (``send_columns``).

Timelines: ``log_time`` (timestamps) and ``time`` (duration since the start). Positions are shifted
to a local origin (Rerun stores float32); the origin is logged at ``/world/origin``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ddr_replay.memory import release_freed
from ddr_replay.outputs import finish_temp, temp_beside
from ddr_replay.viz.scene import Scene

COLORS = {
    "reference": (160, 160, 160),
    "ground_truth": (40, 40, 40),
    "wheel_odom": (230, 140, 30),
    "lidar_odom": (40, 120, 220),
    "visual_odom": (160, 60, 200),
    "fused": (30, 170, 90),
}


def _times(rr, t_ns: np.ndarray, start_ns: int):
    t = np.asarray(t_ns, np.int64)
    return [
        rr.TimeColumn("log_time", timestamp=t.astype("datetime64[ns]")),
        rr.TimeColumn("time", duration=(t - start_ns).astype("timedelta64[ns]")),
    ]


BATCH_ROWS = 20_000  # rows per send: rerun copies what it is sent, so a long log goes in slices


def _send(rec, rr, path: str, t_ns: np.ndarray, start_ns: int, columns) -> None:
    """``columns(rows)`` of ``path`` sent slice by slice, each flushed to the file before the next:
    the recording of an hour costs the memory of a slice, not of the hour."""
    n = len(t_ns)
    for a in range(0, max(n, 1), BATCH_ROWS):
        rows = slice(a, min(n, a + BATCH_ROWS))
        rec.send_columns(path, indexes=_times(rr, t_ns[rows], start_ns), columns=columns(rows))
    if n > BATCH_ROWS:
        rec.flush()
        release_freed()


def _ellipse(center: np.ndarray, cov: np.ndarray, k: float = 2.0, n: int = 24) -> np.ndarray:
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.sqrt(np.maximum(w, 0.0)) * k
    a = np.linspace(0, 2 * np.pi, n)
    return center + (v @ (w[:, None] * np.stack([np.cos(a), np.sin(a)]))).T


def blueprint(scene: Scene, three_d: bool):
    import rerun.blueprint as rrb

    series = [
        rrb.TimeSeriesView(origin=f"/{group}", name=group.replace("_", " "))
        for group in ("errors", "velocity", "yaw_rate")
        if any(k.startswith(group + "/") for k in scene.series)
    ]
    tabs = [
        rrb.TimeSeriesView(origin=f"/{group}", name=group.replace("_", " "))
        for group in ("rbf", "innovation", "nis", "dropout", "imu", "commands")
        if any(k.startswith(group + "/") for k in scene.series)
    ]
    right = series + ([rrb.Tabs(*tabs)] if tabs else [])
    views: list[rrb.Spatial2DView | rrb.Spatial3DView] = [rrb.Spatial2DView(origin="/world", name="top-down")]
    if three_d:
        views.append(rrb.Spatial3DView(origin="/world3d", name="3-D"))
    left = rrb.Vertical(*views) if len(views) > 1 else views[0]
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Vertical(*right)) if right else left, collapse_panels=True)


def preload() -> None:
    """Imports what writing a recording needs (a side process does it ahead of its job)."""
    import rerun
    import rerun.blueprint  # noqa: F401


def write_recording(scene: Scene, out: str | Path) -> dict:
    """Write ``scene`` to ``out`` (atomically); returns what was logged."""
    import rerun as rr

    out = Path(out)
    ox, oy = scene.origin()
    three_d = any(p.z is not None and p.z.size and float(np.ptp(p.z)) > 0.05 for p in scene.paths.values())
    tmp = str(temp_beside(out))
    entities: list[str] = []
    try:
        rec = rr.RecordingStream("ddr_replay", recording_id=scene.name)
        rec.save(tmp, default_blueprint=blueprint(scene, three_d))
        rec.log(
            "/world/origin",
            rr.TextDocument(f"positions relative to ({ox:.3f}, {oy:.3f}) m in the world frame"),
            static=True,
        )
        if scene.reference is not None:
            ref = scene.reference
            rec.log(
                "/world/reference",
                rr.LineStrips2D([np.column_stack([ref.x - ox, ref.y - oy])], colors=[COLORS["reference"]], radii=0.004),
                static=True,
            )
            entities.append("/world/reference")
        for name, p in scene.paths.items():
            # positions are formed slice by slice: a long log's path is not copied whole
            xy = lambda rows, p=p: np.column_stack([p.x[rows] - ox, p.y[rows] - oy])  # noqa: E731
            color = COLORS.get(name, (120, 120, 120))
            rec.log(
                f"/world/{name}/path",
                rr.LineStrips2D([xy(slice(None)).astype(np.float32)], colors=[color], radii=0.003),
                static=True,
            )
            _send(
                rec,
                rr,
                f"/world/{name}/pose",
                p.t_ns,
                scene.start_ns,
                lambda rows, xy=xy: rr.Points2D.columns(positions=xy(rows)).partition(np.ones(len(xy(rows)), int)),
            )
            entities += [f"/world/{name}/path", f"/world/{name}/pose"]
            if p.yaw is not None and name == "fused":

                def heading(rows, p=p, xy=xy):
                    origins = xy(rows)
                    vectors = 0.1 * np.column_stack([np.cos(p.yaw[rows]), np.sin(p.yaw[rows])])
                    return rr.Arrows2D.columns(origins=origins, vectors=vectors).partition(np.ones(len(origins), int))

                _send(rec, rr, "/world/fused/heading", p.t_ns, scene.start_ns, heading)
                entities.append("/world/fused/heading")
            if three_d and p.z is not None:
                rec.log(
                    f"/world3d/{name}",
                    rr.LineStrips3D([np.column_stack([xy(slice(None)), p.z]).astype(np.float32)], colors=[color]),
                    static=True,
                )
        if scene.covariance is not None:
            t, centers, covs = scene.covariance
            strips = [_ellipse(c - (ox, oy), P) for c, P in zip(centers, covs, strict=True)]
            rec.send_columns(
                "/world/fused/covariance",
                indexes=_times(rr, t, scene.start_ns),
                columns=rr.LineStrips2D.columns(strips=strips).partition(np.ones(len(strips), int)),
            )
            entities.append("/world/fused/covariance")
        if scene.rejected:
            pts = np.array([(x - ox, y - oy) for _t, x, y, _s in scene.rejected])
            rec.log(
                "/world/rejected",
                rr.Points2D(pts, colors=[(220, 40, 40)], radii=0.012, labels=[s for *_r, s in scene.rejected]),
                static=True,
            )
            entities.append("/world/rejected")
        for path, s in scene.series.items():
            values = np.asarray(s.values)
            if values.ndim == 1:
                _send(
                    rec,
                    rr,
                    f"/{path}",
                    s.t_ns,
                    scene.start_ns,
                    lambda rows, v=values: rr.Scalars.columns(scalars=v[rows]),
                )
                entities.append(f"/{path}")
            else:
                for k in range(values.shape[1]):
                    name = s.names[k] if k < len(s.names) else str(k)
                    _send(
                        rec,
                        rr,
                        f"/{path}/{name}",
                        s.t_ns,
                        scene.start_ns,
                        lambda rows, v=values[:, k]: rr.Scalars.columns(scalars=v[rows]),
                    )
                    entities.append(f"/{path}/{name}")
        for topic, intervals in scene.dropouts.items():
            if not intervals:
                continue
            t = np.array([v for a, b in intervals for v in (a, a, b, b)], np.int64)
            level = np.tile([0.0, 1.0, 1.0, 0.0], len(intervals))
            name = topic.strip("/").replace("/", "_")
            rec.send_columns(
                f"/dropout/{name}", indexes=_times(rr, t, scene.start_ns), columns=rr.Scalars.columns(scalars=level)
            )
            entities.append(f"/dropout/{name}")
        rec.disconnect()  # writes the footer: only then does the file read back
        finish_temp(Path(tmp), out)  # the umask's mode; never onto a device or a folder
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return {"path": str(out), "entities": entities, "origin": [ox, oy], "three_d": three_d}
