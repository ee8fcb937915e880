"""Reference trajectories: pose, feed-forward velocity and its derivative at any time.

``at(t)`` takes seconds since the reference's start (scalar or array) and returns a
``ReferenceSample`` with ``x, y, theta`` (world frame), ``v, omega`` (the feed-forward ``v_d,
omega_d``) and ``dv, domega``. A circle (docs/method.md section 6): ``x = cx + r cos(w t + phase)``,
``y = cy + r sin(w t + phase)``, ``theta = atan2(y', x')``, ``v = r |w|``, ``omega = w``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, cast

import numpy as np
import numpy.typing as npt

from ddr_replay.errors import ConfigError
from ddr_replay.geometry import wrap_angle

if TYPE_CHECKING:
    from ddr_replay.records import TimeSeries
    from ddr_replay.scenario.controller_config import ReferenceConfig


@dataclass(frozen=True)
class ReferenceSample:
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    dv: np.ndarray
    domega: np.ndarray


class Reference(Protocol):
    """What the controller tracks: ``Circle``, ``Line``, ``FigureEight``, ``Path2D`` or any object with ``at``."""

    def at(self, t: npt.ArrayLike) -> ReferenceSample: ...


@dataclass(frozen=True)
class Circle:
    cx: float
    cy: float
    r: float
    omega: float  # signed: > 0 counter-clockwise
    phase: float = 0.0
    kind: str = "circle"

    def at(self, t: npt.ArrayLike) -> ReferenceSample:
        t = np.asarray(t, float)
        a = self.omega * t + self.phase
        x = self.cx + self.r * np.cos(a)
        y = self.cy + self.r * np.sin(a)
        # atan2(y', x') of the tangent; wrap_angle is typed ``np.ndarray | float``: an array in, an array out
        theta = cast(np.ndarray, wrap_angle(a + np.sign(self.omega) * np.pi / 2))
        one = np.ones_like(t)
        return ReferenceSample(x, y, theta, self.r * abs(self.omega) * one, self.omega * one, 0 * t, 0 * t)


@dataclass(frozen=True)
class Line:
    x0: float
    y0: float
    heading: float
    speed: float
    kind: str = "line"

    def at(self, t: npt.ArrayLike) -> ReferenceSample:
        t = np.asarray(t, float)
        one = np.ones_like(t)
        return ReferenceSample(
            self.x0 + self.speed * t * np.cos(self.heading),
            self.y0 + self.speed * t * np.sin(self.heading),
            self.heading * one,
            self.speed * one,
            0 * t,
            0 * t,
            0 * t,
        )


@dataclass(frozen=True)
class FigureEight:
    """Lemniscate of Gerono: ``x = cx + a sin(w t)``, ``y = cy + (a / 2) sin(2 w t)``."""

    cx: float
    cy: float
    a: float
    omega: float
    kind: str = "figure8"

    def at(self, t: npt.ArrayLike) -> ReferenceSample:
        t = np.asarray(t, float)
        w, a = self.omega, self.a
        s = w * t
        x, y = self.cx + a * np.sin(s), self.cy + 0.5 * a * np.sin(2 * s)
        dx, dy = a * w * np.cos(s), a * w * np.cos(2 * s)
        ddx, ddy = -a * w * w * np.sin(s), -2 * a * w * w * np.sin(2 * s)
        dddx, dddy = -a * w**3 * np.cos(s), -4 * a * w**3 * np.cos(2 * s)
        v = np.hypot(dx, dy)
        cross = dx * ddy - dy * ddx
        omega = cross / np.maximum(v * v, 1e-12)
        dv = (dx * ddx + dy * ddy) / np.maximum(v, 1e-12)
        dcross = dx * dddy - dy * dddx
        domega = (dcross * v * v - cross * 2 * v * dv) / np.maximum(v**4, 1e-12)
        return ReferenceSample(x, y, np.arctan2(dy, dx), v, omega, dv, domega)


@dataclass(frozen=True)
class Path2D:
    """A time-stamped reference path (from a file or a pose topic), interpolated; velocities by
    finite differences of the path."""

    t: np.ndarray  # seconds since the reference start
    px: np.ndarray
    py: np.ndarray
    kind: str = "path"

    def at(self, t: npt.ArrayLike) -> ReferenceSample:
        t = np.asarray(t, float)
        x = np.interp(t, self.t, self.px)
        y = np.interp(t, self.t, self.py)
        dx = np.gradient(self.px, self.t)
        dy = np.gradient(self.py, self.t)
        heading = np.unwrap(np.arctan2(dy, dx))
        speed = np.hypot(dx, dy)
        omega = np.gradient(heading, self.t)
        dv = np.gradient(speed, self.t)
        domega = np.gradient(omega, self.t)
        return ReferenceSample(
            x,
            y,
            cast(np.ndarray, wrap_angle(np.interp(t, self.t, heading))),  # an array in, an array out
            np.interp(t, self.t, speed),
            np.interp(t, self.t, omega),
            np.interp(t, self.t, dv),
            np.interp(t, self.t, domega),
        )


def path_from_file(path: str | Path) -> Path2D:
    """TUM (``t x y z qx qy qz qw``, seconds) or CSV with columns t (or t_ns), x, y."""
    import warnings

    from ddr_replay.checks import MAX_MAGNITUDE
    from ddr_replay.yamlio import read_text

    path = Path(path)
    text = read_text(path)  # missing, a folder, a fifo, unreadable: one line naming it
    try:
        with warnings.catch_warnings():  # numpy warns of an empty file on stderr; the error below says it
            warnings.simplefilter("ignore")
            path2d = _read_path(path, text)
    except (ValueError, KeyError, IndexError) as err:  # pandas' / numpy's parse errors
        raise ConfigError(
            f"reference file does not parse ({str(err).splitlines()[0] if str(err) else err})", path=path
        ) from None
    t, px, py = path2d.t, path2d.px, path2d.py
    values = np.concatenate([t, px, py])
    if t.size < 2 or not (np.isfinite(values).all() and (np.abs(values) <= MAX_MAGNITUDE).all()):
        raise ConfigError(
            f"reference file: needs at least 2 poses, every t, x, y a finite number of at most {MAX_MAGNITUDE:g}",
            path=path,
        )
    if not (np.diff(t) > 0).all():
        raise ConfigError("reference file: times must increase from row to row", path=path)
    return path2d


def _read_path(path: Path, text: str) -> Path2D:
    first = next((ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")), "")
    if "," in first:
        import pandas as pd

        frame = pd.read_csv(path)
        if "t_ns" in frame:
            t = (frame["t_ns"].to_numpy(np.int64) - int(frame["t_ns"].iloc[0])) / 1e9
        elif "t" in frame:
            t = frame["t"].to_numpy(float) - float(frame["t"].iloc[0])
        else:
            raise ConfigError("reference CSV needs a t or t_ns column, and x, y", path=path)
        return Path2D(t, frame["x"].to_numpy(float), frame["y"].to_numpy(float))
    table = np.loadtxt(path, comments="#", ndmin=2)
    if table.shape[1] < 3:
        raise ConfigError("reference file: expected TUM columns t x y z qx qy qz qw", path=path)
    return Path2D(table[:, 0] - table[0, 0], table[:, 1], table[:, 2])


def fit_circle(t_s: np.ndarray, x: np.ndarray, y: np.ndarray) -> Circle:
    """A circle reference fitted to a driven path: centre and radius by least squares (Kasa), rate and
    phase from the unwrapped angle about the centre, linear in time."""
    t_s, x, y = (np.asarray(v, float) for v in (t_s, x, y))
    if t_s.size < 3:
        raise ConfigError("too few poses to fit a circle reference")
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    (p, q, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = p / 2.0, q / 2.0
    r = float(np.sqrt(c + cx * cx + cy * cy))
    angle = np.unwrap(np.arctan2(y - cy, x - cx))
    omega, phase = np.polyfit(t_s, angle, 1)
    return Circle(float(cx), float(cy), r, float(omega), float(wrap_angle(phase)))


# ``--reference fit`` is refused unless the path is a circle driven along it (thresholds chosen so that
# every sample log passes, with margin, and a driven square or a straight line fails):
FIT_MAX_RADIAL_REL = 0.15  # RMS radial distance of the path from the circle, relative to r
FIT_MIN_REVOLUTIONS = 0.5  # angle the path sweeps about the centre, in revolutions
FIT_MAX_HEADING_RMS = 0.35  # rad (20 deg): RMS of the heading against the circle's tangent
FIT_RULE = (
    f"RMS radial residual at most {FIT_MAX_RADIAL_REL:.0%} of r, at least {FIT_MIN_REVOLUTIONS:g} revolution "
    f"swept, heading within {FIT_MAX_HEADING_RMS:g} rad RMS of the circle's tangent"
)


FIT_MIN_EXTENT_M = 0.01  # a path that never leaves 1 cm of its start has no circle to fit


class ReferenceFitError(ConfigError):
    """``--reference fit`` on a path that is not a circle."""


def circle_fit(
    t_s: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray | None = None, *, source: str = "path"
) -> tuple[Circle, dict]:
    """``fit_circle`` and how well the path matches it: ``rms_residual_m`` (RMS radial distance of the
    path from the circle), ``rms_residual_rel`` (that over r), ``revolutions`` (the angle swept about the
    centre) and ``heading_rms_rad`` (the heading against the circle's tangent, where ``theta`` is given).
    Raises ``ReferenceFitError``, with these numbers, when the path is not a circle (``FIT_RULE``)."""
    t_s, x, y = (np.asarray(v, float) for v in (t_s, x, y))
    extent = float(np.nanmax(np.hypot(x - x[0], y - y[0]))) if x.size else 0.0
    if not extent >= FIT_MIN_EXTENT_M:  # (NaN too) a robot that turns on the spot, or an IMU alone
        raise ReferenceFitError(
            f"`reference` fit: the {source} does not move (it stays within {extent:.3f} m of its start): no "
            "circle to fit. Give the reference with `reference` circle:cx,cy,r,omega, file:PATH or topic:/name"
        )
    with np.errstate(all="ignore"):
        fitted = fit_circle(t_s, x, y)
        radial = np.hypot(x - fitted.cx, y - fitted.cy) - fitted.r
        rms = float(np.sqrt(np.mean(radial * radial)))
        angle = np.unwrap(np.arctan2(y - fitted.cy, x - fitted.cx))
        revolutions = float((angle.max() - angle.min()) / (2 * np.pi))
        heading = None
        if theta is not None:
            tangent = angle + np.sign(fitted.omega) * np.pi / 2
            heading = float(np.sqrt(np.mean(wrap_angle(np.asarray(theta, float) - tangent) ** 2)))
        rel = rms / fitted.r if fitted.r > 0 else float("inf")
    quality = {
        "cx": fitted.cx,
        "cy": fitted.cy,
        "r": fitted.r,
        "omega": fitted.omega,
        "phase": fitted.phase,
        "rms_residual_m": rms,
        "rms_residual_rel": rel,
        "revolutions": revolutions,
        "heading_rms_rad": heading,
        "source": source,
        "rule": FIT_RULE,
    }
    finite = all(np.isfinite(v) for v in (fitted.cx, fitted.cy, fitted.r, fitted.omega, rms, revolutions))
    failed = [
        name
        for name, bad in (
            ("no finite circle", not finite or fitted.omega == 0),
            ("radial residual", not rel <= FIT_MAX_RADIAL_REL),
            ("revolutions", not revolutions >= FIT_MIN_REVOLUTIONS),
            ("heading", heading is not None and not heading <= FIT_MAX_HEADING_RMS),
        )
        if bad
    ]
    if failed:
        raise ReferenceFitError(
            f"`reference` fit: the {source} is not a circle ({', '.join(failed)}): the fitted circle (centre "
            f"({fitted.cx:.3f}, {fitted.cy:.3f}), "
            f"r {fitted.r:.3f} m, omega {fitted.omega:.3f} rad/s) leaves an RMS radial residual of {rms:.3f} m "
            f"({rel:.1%} of r), sweeps {revolutions:.2f} revolution"
            + (f", heading {heading:.3f} rad RMS off its tangent" if heading is not None else "")
            + f"; a fit needs {FIT_RULE}. Give the reference with `reference` circle:cx,cy,r,omega, file:PATH or "
            "topic:/name"
        )
    return fitted, quality


def make_reference(
    cfg: ReferenceConfig, *, poses: TimeSeries | None = None, t0_ns: int = 0
) -> Circle | Line | FigureEight | Path2D:
    """The reference object of a ReferenceConfig. A ``path`` of ``topic:NAME`` takes ``poses``, that
    topic's record (anything with ``t_ns`` and ``position``: the pipeline reads it from the log)."""
    if cfg.kind == "circle":
        return Circle(cfg.cx, cfg.cy, cfg.r, cfg.omega, cfg.phase)
    if cfg.kind == "line":
        return Line(cfg.x0, cfg.y0, cfg.heading, cfg.speed)
    if cfg.kind == "figure8":
        return FigureEight(cfg.cx, cfg.cy, cfg.a, cfg.omega)
    if cfg.kind == "path":
        if cfg.path.startswith("topic:"):
            if poses is None:
                raise ConfigError("a reference topic needs the log")
            if not hasattr(poses, "position"):
                raise ConfigError(f"reference topic {cfg.path[6:]} carries no poses")
            keep = poses.t_ns >= t0_ns
            return Path2D((poses.t_ns[keep] - t0_ns) / 1e9, poses.position[keep, 0], poses.position[keep, 1])
        return path_from_file(cfg.path)
    raise ConfigError(f"unknown reference kind {cfg.kind!r}")
