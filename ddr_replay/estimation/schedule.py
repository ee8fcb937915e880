"""In which order measurements are fused, and when the filter publishes.

Default (``stamp_order``): every measurement in header-stamp order. Ties are broken, stably, by the
input's place in the configuration (odom0, odom1, ..., pose0, ..., twist0, ..., imu0, ...), then by
part (pose, then twist, then acceleration), then by message order: robot_localization leaves the
order of equal stamps to its heap. The published odometry is the state after the last measurement
of each period of the configured ``frequency``.

``timer_order`` emulates the live node on log (arrival) time: a timer at ``frequency`` pops, at each
tick, every arrived measurement stamped at or before the tick; an empty queue for ``sensor_timeout``
predicts to the tick; ``predict_to_current_time`` predicts to every tick; a tick publishes when the
last measurement time moved.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import overload

import numpy as np

from ddr_replay.estimation.codes import EVENT_MEASUREMENT, EVENT_PREDICT  # re-exported
from ddr_replay.estimation.measurement import Measurements
from ddr_replay.scenario.ekf_config import EkfConfig


@dataclass(frozen=True, eq=False)
class Schedule:
    kind: np.ndarray  # (e,) int64: EVENT_MEASUREMENT or EVENT_PREDICT
    index: np.ndarray  # (e,) int64: measurement row (measurement events), -1 otherwise
    t_ns: np.ndarray  # (e,) int64: the measurement's stamp, or the tick predicted to
    output: np.ndarray  # (e,) bool: the node publishes the state after this event

    def __len__(self) -> int:
        return int(self.kind.shape[0])


def fusion_order(meas: Measurements) -> np.ndarray:
    """Row order: stamp, then configuration order of the input, then part, then message order; without
    the rows dropped in preparation (``meas.drop``: out of order, nothing finite), which are only counted."""
    order = np.lexsort((meas.seq, meas.part, meas.sensor, meas.t_ns))
    kept: np.ndarray = order[meas.drop[order] == 0]
    return kept


@overload
def publication_period(t_ns: np.ndarray, origin_ns: int, cfg: EkfConfig) -> np.ndarray: ...
@overload
def publication_period(t_ns: np.integer, origin_ns: int, cfg: EkfConfig) -> np.floating: ...
def publication_period(t_ns: np.ndarray | np.integer, origin_ns: int, cfg: EkfConfig) -> np.ndarray | np.floating:
    """The period of ``frequency`` (counted from ``origin_ns``) each stamp falls in: the node publishes
    once per period. One formula for the whole-log schedule and the windowed release."""
    period: np.ndarray | np.floating = np.floor((t_ns - origin_ns) / (1e9 / cfg.frequency))
    return period


def stamp_order(meas: Measurements, cfg: EkfConfig, origin_ns: int | None = None) -> Schedule:
    """Fusion order; a row is published when the next one falls in a later period of ``frequency``
    (periods counted from ``origin_ns``, the first measurement's stamp unless given: a windowed
    replay gives the whole log's)."""
    order = fusion_order(meas)
    t = meas.t_ns[order]
    output = np.zeros(t.size, bool)
    if t.size:
        tick = publication_period(t, t[0] if origin_ns is None else origin_ns, cfg).astype(np.int64)
        output[:-1] = tick[1:] > tick[:-1]
        output[-1] = True
    return Schedule(np.zeros(t.size, np.int64), order.astype(np.int64), t.astype(np.int64), output)


def timer_order(meas: Measurements, cfg: EkfConfig, arrival_offset_ns: int = 0) -> Schedule:
    """``arrival_offset_ns`` moves log times onto the stamps' clock (the node's clock)."""
    order = fusion_order(meas)
    arrival = meas.log_ns + arrival_offset_ns
    by_arrival = np.argsort(arrival, kind="stable")
    by_arrival = by_arrival[meas.drop[by_arrival] == 0]
    rank = np.empty(len(meas), np.int64)
    rank[order] = np.arange(order.size)
    kinds: list[int] = []
    index: list[int] = []
    times: list[int] = []
    output: list[bool] = []
    if not order.size:
        return Schedule(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool))
    period = 1e9 / cfg.frequency
    timeout = round(cfg.timeout_s * 1e9)
    start = int(arrival[by_arrival[0]])
    end = int(max(arrival[order].max(), meas.t_ns[order].max())) + int(period)
    queue: list[tuple[int, int]] = []  # (fusion rank, row)
    arrived = 0
    initialized = False
    last = 0  # the last measurement time: read only once initialized, which sets it
    published: int | None = None
    k = 0
    while True:
        tick = start + round(k * period)
        if tick > end and not queue:
            break
        k += 1
        while arrived < by_arrival.size and arrival[by_arrival[arrived]] <= tick:
            row = int(by_arrival[arrived])
            heapq.heappush(queue, (int(rank[row]), row))
            arrived += 1
        if not queue:
            if initialized and tick - last >= timeout:
                _emit(kinds, index, times, output, EVENT_PREDICT, -1, tick)
                last = tick
        else:
            while queue and meas.t_ns[queue[0][1]] <= tick:
                _r, row = heapq.heappop(queue)
                t = int(meas.t_ns[row])
                _emit(kinds, index, times, output, EVENT_MEASUREMENT, row, t)
                if not initialized:
                    initialized, last = True, t
                elif t >= last:
                    last = t
        if cfg.predict_to_current_time and initialized and tick > last:
            _emit(kinds, index, times, output, EVENT_PREDICT, -1, tick)
            last = tick
        if initialized and kinds and (published is None or last > published):
            output[-1] = True
            published = last
        if tick > end + 10 * int(period):  # stamps far in the future of every arrival never get fused
            break
    return Schedule(
        np.asarray(kinds, np.int64), np.asarray(index, np.int64), np.asarray(times, np.int64), np.asarray(output, bool)
    )


def _emit(
    kinds: list[int], index: list[int], times: list[int], output: list[bool], kind: int, row: int, t: int
) -> None:
    """One event of ``timer_order``, not published (yet)."""
    kinds.append(kind)
    index.append(row)
    times.append(t)
    output.append(False)
