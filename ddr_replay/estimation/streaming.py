"""The EKF fed tick by tick, for a closed loop (the simulator's controller reads it at 20 Hz).

``advance(t)`` fuses everything added since the last call, in the same order and with the same
preparation as the offline replay of the finished log, so that a re-simulation of that log sees
the very states the controller saw. Each topic keeps its first message (the anchor of relative
inputs) and its last one (the previous pose of differential inputs, the running stamp of the
age check) as context for the next batch.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ddr_replay import records as rec
from ddr_replay.estimation.engine_common import EngineResult, ProcessInputs
from ddr_replay.estimation.measurement import Measurements
from ddr_replay.estimation.prepare import Frames, _arrival_keep, initial_variance_fix, prepare_sensor
from ddr_replay.estimation.schedule import Schedule, publication_period, stamp_order
from ddr_replay.scenario.ekf_config import EkfConfig, SensorConfig


class StreamingEkf:
    def __init__(
        self, cfg: EkfConfig, inputs: list[tuple[int, SensorConfig, str]], frames: Frames, engine: str = "fast"
    ) -> None:
        self.cfg = cfg
        self.inputs = inputs
        self.frames = frames
        self.state = ProcessInputs(
            x0=np.asarray(cfg.initial_state, float).copy(),
            P0=np.asarray(cfg.initial_estimate_covariance, float).copy(),
            Q=np.asarray(cfg.process_noise_covariance, float),
            dynamic_q=cfg.dynamic_process_noise_covariance,
            gravity=cfg.gravitational_acceleration,
        )
        self._run: Callable[[Measurements, Schedule, ProcessInputs], EngineResult]
        if engine == "fast":
            from ddr_replay.estimation import engine_fast

            self._run = engine_fast.run
        else:
            from ddr_replay.estimation import engine_filterpy

            self._run = engine_filterpy.run
        topics = {t for _i, _s, t in inputs}
        self._pending: dict[str, list[rec.TimeSeries]] = {t: [] for t in topics}
        self._context: dict[str, rec.TimeSeries | None] = {t: None for t in topics}
        self._seen: dict[str, int] = dict.fromkeys(topics, 0)
        self.batch: tuple[Measurements, Schedule, EngineResult] | None = None  # what the last advance fused
        self._carry: Measurements | None = None  # prepared rows that wait for the next advance
        self._origin: int | None = None  # the first stamp: where the publication periods start
        self.initial_counts: dict[int, dict[tuple[str, str], int]] = {}  # prepare.initial_variance_fix

    def add(self, topic: str, samples: rec.TimeSeries) -> None:
        if topic in self._pending and len(samples):
            self._pending[topic].append(samples)

    @property
    def x(self) -> np.ndarray:
        return self.state.x0

    @property
    def initialized(self) -> bool:
        return self.state.initialized

    def advance(self, before_ns: int | None = None) -> np.ndarray:
        """Fuse the samples added so far (only those stamped before ``before_ns`` when given: the
        rest waits); the state after the last of them. ``batch`` holds what this call fused."""
        parts: list[Measurements] = []
        batches: dict[str, rec.TimeSeries] = {}
        for topic, pending in self._pending.items():
            if pending:
                whole = type(pending[0]).concat(pending) if len(pending) > 1 else pending[0]
                pending.clear()
                if before_ns is not None:  # a topic's samples come in stamp order: a prefix is ready
                    ready = int(np.searchsorted(whole.t_ns, before_ns, side="left"))
                    if ready < len(whole):
                        pending.append(whole.select(np.arange(ready, len(whole))))
                    if ready == 0:
                        continue
                    whole = whole.select(np.arange(ready)) if ready < len(whole) else whole
                batches[topic] = whole
        for index, sensor, topic in self.inputs:
            if topic not in batches:
                continue
            new = batches[topic]
            context = self._context[topic]
            chunk = new if context is None else type(new).concat([context, new])
            c = 0 if context is None else len(context)
            offset = self._seen[topic] - c  # global row number of chunk row 0
            for m in prepare_sensor(chunk, sensor, index, self.cfg, self.frames):
                keep = np.flatnonzero(m.seq >= c)
                m = m.take(keep)
                parts.append(
                    Measurements(*(getattr(m, f) if f != "seq" else m.seq + offset for f in m.__dataclass_fields__))
                )
        for topic, new in batches.items():
            context = self._context[topic]
            chunk = new if context is None else type(new).concat([context, new])
            kept = _arrival_keep(chunk)
            first = chunk.select(np.array([0])) if context is None else context.select(np.array([0]))
            last = chunk.select(kept[-1:]) if kept.size else first
            self._context[topic] = type(new).concat([first, last])
            self._seen[topic] += len(new)
        meas = Measurements.concat(([self._carry] if self._carry is not None else []) + parts)
        self._carry = None
        self.batch = None
        if before_ns is not None and len(meas):
            # Publication goes by periods of ``frequency``: the rows of the period that ``before_ns``
            # falls in wait for the next call, so that whether a row is published (the next row is in
            # a later period) is known when it is fused.
            if self._origin is None:
                self._origin = int(meas.t_ns.min())  # nothing later can be stamped before it
            late = publication_period(meas.t_ns, self._origin, self.cfg) >= publication_period(
                np.int64(before_ns), self._origin, self.cfg
            )
            if late.any():
                self._carry = meas.take(np.flatnonzero(late))
                meas = meas.take(np.flatnonzero(~late))
        if len(meas):
            schedule = stamp_order(meas, self.cfg, self._origin)
            meas, initial = initial_variance_fix(meas, schedule, self.state)
            self.initial_counts.update(initial)  # (only the batch that initializes has any)
            result = self._run(meas, schedule, self.state)
            if result.final_x is None or result.final_P is None:
                raise RuntimeError("the EKF engine returned no final state")  # both engines always set it
            self.batch = (meas, schedule, result)
            self.state = ProcessInputs(
                x0=result.final_x,
                P0=result.final_P,
                Q=self.state.Q,
                dynamic_q=self.state.dynamic_q,
                gravity=self.state.gravity,
                initialized=result.initialized,
                last_t_ns=result.last_t_ns,
            )
        return self.state.x0
