"""The EKF over a long log in bounded memory: fed window by window of log time, it fuses each batch
as soon as no later message can be stamped before it, and keeps only what the later stages use.

It gives the whole-log replay's (``replay_ekf``) result on the whole log (the same measurements in the same order
through the same kernel: a test holds the states to it bit for bit) for the replays that need no view of the
whole log at once: stamp order (no timer emulation), no use_control, no faults. ``windowed_reason``
says why a configuration needs the whole log.

The release rule: a topic's later messages cannot be stamped before the newest stamp it delivered
(robot_localization drops a message older than the previous one on its topic, and so is that
message dropped here, on arrival), so everything stamped before the oldest of those newest stamps,
over the topics that still have messages to come, is final.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar, cast

import numpy as np

from ddr_replay import records as rec
from ddr_replay import timebase as clock
from ddr_replay.estimation.prepare import Frames, _arrival_keep, covariance_counts
from ddr_replay.estimation.replay import (
    EkfRun,
    Engine,
    Resolved,
    SensorStats,
    SensorSums,
    add_counts,
    add_stat_sums,
    drop_notes,
    sensor_stats_of,
)
from ddr_replay.estimation.streaming import StreamingEkf
from ddr_replay.scenario.ekf_config import EkfConfig

T = TypeVar("T")


class WholeLogNeeded(Exception):  # noqa: N818 - a signal to fall back, not an error
    """Raised before the first batch when the log turns out to need the whole-log replay (its sensor
    topics stamp in different clocks, which the whole-log read reconciles over the whole log)."""


def windowed_reason(cfg: EkfConfig, *, faults: Sequence = (), time_source: str = "header") -> str | None:
    """Why this replay needs the whole log at once (None: it can run window by window)."""
    if cfg.emulate_timer:
        return "the timer emulation orders by arrival over the whole log"
    if cfg.control.enabled:
        return "use_control times the commands against the whole log's clock offset"
    if faults:
        return "faults are applied to whole topics"
    if time_source != "header":
        return "log-time replays are read whole"
    return None


class WindowedEkf:
    """Feed it each window of the log (``feed``), then ``finish``; each returns the batch it fused as
    an ``EkfRun`` of that batch (None when nothing was final yet). ``cfg`` with its sensors' kinds
    resolved, ``resolved`` the (index, sensor, topic) it fuses, ``counts`` the messages each topic will
    deliver (None: unknown, waited for until the end); ``pipeline.estimating.windowed_ekf`` makes one
    for a log."""

    def __init__(
        self,
        cfg: EkfConfig,
        resolved: Resolved,
        frames: Frames,
        counts: Mapping[str, int | None],
        *,
        notes: Sequence[str] = (),
        engine: Engine = "fast",
    ) -> None:
        self.config = cfg
        self.notes = list(cfg.notes) + list(notes)
        self.topics = {s.name: t for _i, s, t in resolved}
        self.engine = engine
        self.stream = StreamingEkf(cfg, resolved, frames, engine=engine)
        self._frames = frames
        self._left: dict[str, float] = {
            t: float("inf") if (n := counts.get(t)) is None else n for t in set(self.topics.values())
        }
        self._newest: dict[str, int | None] = dict.fromkeys(self._left)  # newest stamp delivered
        self.delivered = dict.fromkeys(self._left, 0)  # messages per topic, and those dropped on arrival:
        self.out_of_order = dict.fromkeys(self._left, 0)  # stamped older than an earlier one of the topic
        self._offsets: dict[str, int | None] = {}
        self._inputs = resolved
        self.covariance: dict[int, dict[tuple[str, str], int]] = {}  # sensor index -> covariance_counts
        self._clocks_checked = False
        from ddr_replay.estimation.planarity import Tilt

        self.tilt = Tilt() if cfg.two_d_mode else None  # whether the inputs left two_d_mode's plane

    @property
    def sensor_topics(self) -> list[str]:
        return sorted(self._left)

    def feed(self, window: dict[str, rec.TimeSeries]) -> EkfRun | None:
        for topic in self._left:
            series = window.get(topic)
            if series is None or not len(series):
                continue
            self._left[topic] -= len(series)
            self.delivered[topic] += len(series)
            if self.tilt is not None:
                self.tilt.add(topic, series, self._frames)
            for i, sensor, t in self._inputs:
                if t == topic:
                    self.covariance[i] = add_counts(self.covariance.get(i, {}), covariance_counts(series, sensor))
            if topic not in self._offsets:
                self._offsets[topic] = clock.offset_ns(series)  # the first window's stamp - log time
            kept = self._arrivals(topic, series)
            if len(kept):
                self.stream.add(topic, kept)
        waiting = [self._newest[t] for t, left in self._left.items() if left > 0]
        if any(n is None for n in waiting):
            return None  # a topic that has not started yet may still stamp anything
        started = [n for n in waiting if n is not None]  # all of them
        self._check_clocks()
        return self._advance(min(started) if started else None)

    def finish(self) -> EkfRun | None:
        self._check_clocks()
        return self._advance(None)

    def _check_clocks(self) -> None:
        """Once, before the first batch: the sensor topics stamp in one clock (as the whole-log read
        would find: stamps further apart than half its tolerance send the replay to the whole log)."""
        if self._clocks_checked:
            return
        self._clocks_checked = True
        if any(off is None for off in self._offsets.values()):
            raise WholeLogNeeded("a sensor topic is not ordered by its header stamps")
        offsets = sorted(off for off in self._offsets.values() if off is not None)  # all of them
        if any(b - a > clock.DOMAIN_TOLERANCE_NS // 2 for a, b in itertools.pairwise(offsets)):
            raise WholeLogNeeded("the sensor topics stamp in different clocks")

    def _arrivals(self, topic: str, series: rec.TimeSeries) -> rec.TimeSeries:
        """The window's messages of ``topic`` without those stamped older than an earlier arrival."""
        newest = self._newest[topic]
        keep = np.sort(_arrival_keep(series, newest))
        self.out_of_order[topic] += len(series) - keep.size
        latest = int(series.t_ns.max())
        self._newest[topic] = latest if newest is None else max(newest, latest)
        return series if keep.size == len(series) else series.select(keep)

    def _advance(self, before_ns: int | None) -> EkfRun | None:
        start = time.perf_counter()
        self.stream.advance(before_ns)
        if self.stream.batch is None:
            return None
        meas, schedule, result = self.stream.batch
        return EkfRun(
            self.config, self.topics, meas, schedule, result, self.engine, time.perf_counter() - start, self.notes
        )


STATE_FIELDS = ("t_ns", "x", "y", "theta", "v", "omega", "z")


class FusedRun:
    """What the stages after the EKF use of a windowed replay, gathered batch by batch: the planar
    states, the published position covariances, the rejections, the residuals and the sensor
    statistics. It answers as ``EkfRun`` does (``states``, ``sensor_stats``, ...), without the
    per-measurement arrays (the full trace goes to ``on_trace`` batch by batch)."""

    def __init__(self, ekf: WindowedEkf, on_trace: Callable[[rec.EstimateTrace], None] | None = None) -> None:
        self.config, self.topics, self.engine = ekf.config, ekf.topics, ekf.engine
        self._ekf = ekf
        self.elapsed_s = 0.0
        self.n_measurements = 0
        self._on_trace = on_trace
        self._states: list[rec.StateSamples] = []
        self._cov: list[tuple] = []
        self._rejected: list[tuple] = []
        self._residuals: dict[str, list[tuple]] = {}
        self._sums: dict[int, SensorSums] = {}
        self._final: dict = {}
        self._merged: dict[str, Any] = {}
        self._published: list[np.ndarray] = []
        self._rows = 0

    def add(self, batch: EkfRun | None) -> None:
        if batch is None:
            return
        if self._merged:
            raise RuntimeError("FusedRun: a batch added after the results were read")
        self.elapsed_s += batch.elapsed_s
        self.n_measurements += batch.n_measurements
        if self._on_trace is not None:
            self._on_trace(batch.trace())
        # copies of the few columns kept: views would keep each batch's whole trace alive
        s = batch.states()
        self._published.append(batch.published_rows() + self._rows)
        self._rows += len(s)
        self._states.append(dataclasses.replace(s, **{f: getattr(s, f).copy() for f in STATE_FIELDS}))
        self._cov.append(tuple(a.copy() for a in batch.covariance_xy()))
        self._rejected.append(batch.rejected())
        for label, value in batch.residuals().items():
            self._residuals.setdefault(label, []).append(value)
        self._sums = add_stat_sums(self._sums, batch.stat_sums())
        self._final = batch.final()

    def _cached(self, name: str, make: Callable[[], T]) -> T:
        """``make()`` once; its batches are then dropped (the merged arrays replace them)."""
        if name not in self._merged:
            self._merged[name] = make()
            batches: dict[str, list[rec.StateSamples] | list[tuple] | dict[str, list[tuple]]] = {
                "states": self._states,
                "cov": self._cov,
                "residuals": self._residuals,
            }
            batches[name].clear()
        return cast(T, self._merged[name])  # what ``make`` returned under this name

    def states(self) -> rec.StateSamples:
        def make() -> rec.StateSamples:
            parts = self._states

            def cat(f: str) -> np.ndarray:
                return np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0)

            return rec.StateSamples(
                source=f"fused ({self.config.source})",
                t_ns=cat("t_ns").astype(np.int64),
                x=cat("x"),
                y=cat("y"),
                theta=cat("theta"),
                v=cat("v"),
                omega=cat("omega"),
                z=cat("z"),
            )

        return self._cached("states", make)

    def published_rows(self) -> np.ndarray:
        return np.concatenate(self._published) if self._published else np.zeros(0, np.int64)

    def covariance_xy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        def make() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            t, position, covariance = (
                np.concatenate([c[k] for c in self._cov]) if self._cov else np.zeros((0,) + ((), (2,), (2, 2))[k])
                for k in range(3)
            )
            return t, position, covariance

        return self._cached("cov", make)

    def rejected(self) -> tuple[np.ndarray, list[str]]:
        t = np.concatenate([r[0] for r in self._rejected]) if self._rejected else np.zeros(0, np.int64)
        return t, [label for r in self._rejected for label in r[1]]

    def residuals(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        def make() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
            out = {}
            for label, parts in self._residuals.items():
                measured = np.logical_or.reduce([p[1] for p in parts])
                cols = np.flatnonzero(measured)
                values = []
                for t, m, v, _nis in parts:  # a batch that measured fewer columns: NaN in the others
                    full = np.full((t.size, cols.size), np.nan, np.float32)
                    full[:, np.searchsorted(cols, np.flatnonzero(m))] = v
                    values.append(full)
                out[label] = (
                    np.concatenate([p[0] for p in parts]),
                    measured,
                    np.concatenate(values),
                    np.concatenate([p[3] for p in parts]),
                )
            return out

        return self._cached("residuals", make)

    def _sums_with_drops(self) -> dict[int, SensorSums]:
        """The batches' sums with the messages dropped on arrival (before any batch saw them)."""
        sums = dict(self._sums)
        for i, sensor in enumerate(self.config.sensors):
            if i in sums and sensor.name in self.topics:
                late = self._ekf.out_of_order[self.topics[sensor.name]]
                sums[i] = dataclasses.replace(
                    sums[i],
                    dropped=dataclasses.replace(sums[i].dropped, out_of_order=late),
                    covariance={
                        **self._ekf.covariance.get(i, {}),
                        **self._ekf.stream.initial_counts.get(i, {}),  # prepare.initial_variance_fix
                    },
                )
        return sums

    @property
    def notes(self) -> list[str]:
        messages = {
            i: self._ekf.delivered[self.topics[s.name]]
            for i, s in enumerate(self.config.sensors)
            if s.name in self.topics
        }
        drops = drop_notes(self.config, self.topics, messages, self._sums_with_drops())
        return self._ekf.notes + drops + ([self.flattened] if self.flattened else [])

    @property
    def flattened(self) -> str | None:
        """As ``EkfRun.flattened``, over every window fed."""
        return self._ekf.tilt.note() if self._ekf.tilt is not None else None

    def sensor_stats(self) -> dict[str, SensorStats]:
        return sensor_stats_of(self.config, self.topics, self._sums_with_drops())

    def final(self, start_ns: int | None = None) -> dict:
        if start_ns is None or "t_ns" not in self._final:
            return dict(self._final)
        return {**self._final, "t_from_start_s": (self._final["t_ns"] - start_ns) / 1e9}
