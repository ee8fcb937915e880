"""Re-run the state estimation of a logged run: configuration + the records read from the log -> fused
trajectory and statistics.

``replay_ekf`` takes records, not a log: the series of the sensors' topics, the transforms (``Frames``)
and, with use_control, the commands. ``pipeline.estimating.run_ekf`` resolves the topics of a log,
reads them and calls it."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypedDict, cast, get_args

import numpy as np

from ddr_replay import records as rec
from ddr_replay import timebase as clock
from ddr_replay.errors import ConfigError, EstimationError, UsageError
from ddr_replay.estimation import faults as faults_mod
from ddr_replay.estimation.codes import FUSED, JUDGED, Event, Status
from ddr_replay.estimation.engine_common import ControlInputs, EngineResult, ProcessInputs
from ddr_replay.estimation.measurement import DROP_NON_FINITE, DROP_NONE, PART_NAMES, Measurements
from ddr_replay.estimation.prepare import (
    INITIAL_NEGATIVE,
    Frames,
    _arrival_keep,
    covariance_counts,
    initial_variance_fix,
    prepare_sensor,
)
from ddr_replay.estimation.schedule import Schedule, stamp_order, timer_order
from ddr_replay.estimation.state import AX, STATE_NAMES, TWO_D_INDICES
from ddr_replay.records import RoleMap
from ddr_replay.scenario.ekf_config import EkfConfig, SensorConfig, SensorKind

log = logging.getLogger("ddr_replay")


Engine = Literal["fast", "filterpy"]
ENGINES: tuple[Engine, ...] = get_args(Engine)


@dataclass(frozen=True)
class PartSums:
    """One input part's (pose, twist, acceleration) sums over a replay: they add up over batches."""

    measurements: int
    used: int
    rejected: int
    sq: np.ndarray  # (15,) sum of squared finite innovations per state
    n: np.ndarray  # (15,) finite innovations per state
    nis: float  # sum of the finite NIS
    nis_n: int
    dof: int  # measured states, summed over the judged measurements
    judged: int

    def __add__(self, other: PartSums) -> PartSums:
        return PartSums(**{f.name: getattr(self, f.name) + getattr(other, f.name) for f in dataclasses.fields(self)})


@dataclass(frozen=True)
class Dropped:
    """Measurements left out before the filter, by reason (see ``sensor_stats_of``)."""

    out_of_order: int
    non_finite: int
    not_fused: int

    def __add__(self, other: Dropped) -> Dropped:
        return Dropped(
            self.out_of_order + other.out_of_order, self.non_finite + other.non_finite, self.not_fused + other.not_fused
        )


@dataclass(frozen=True)
class SensorSums:
    """One sensor's sums over a replay (``EkfRun.stat_sums``; ``FusedRun`` adds the batches')."""

    measurements: int
    used: int
    rejected: int
    empty: int
    dropped: Dropped
    non_finite_elements: int
    parts: dict[str, PartSums]
    covariance: dict[tuple[str, str], int] = field(default_factory=dict)  # prepare.covariance_counts

    def __add__(self, other: SensorSums) -> SensorSums:
        parts = dict(self.parts)
        for name, part in other.parts.items():
            parts[name] = part if name not in parts else parts[name] + part
        return SensorSums(
            self.measurements + other.measurements,
            self.used + other.used,
            self.rejected + other.rejected,
            self.empty + other.empty,
            self.dropped + other.dropped,
            self.non_finite_elements + other.non_finite_elements,
            parts,
            add_counts(self.covariance, other.covariance),
        )


def add_counts(a: dict[tuple[str, str], int], b: dict[tuple[str, str], int]) -> dict[tuple[str, str], int]:
    out = dict(a)
    for key, n in b.items():
        out[key] = out.get(key, 0) + n
    return out


class PartStats(TypedDict):
    measurements: int
    used: int
    rejected: int
    innovation_rms: dict[str, float]
    nis_mean: float | None
    nis_dof_mean: float | None


class SensorStats(TypedDict):
    """One sensor's entry of ``sensor_stats`` (the ``sensors`` of the ekf and run summaries)."""

    label: str
    topic: str | None
    measurements: int
    used: int
    rejected: int
    empty: int
    dropped: dict[str, int]  # Dropped's fields
    non_finite_elements: int
    parts: dict[str, PartStats]
    covariance: dict[str, dict[str, int]]  # reason ("not_provided", "negative_variance") -> part -> messages


@dataclass
class EkfRun:
    """Everything one replay produced, kept for the outputs and for later stages."""

    config: EkfConfig
    topics: dict[str, str]  # sensor name -> topic
    measurements: Measurements
    schedule: Schedule
    result: EngineResult
    engine: Engine
    elapsed_s: float
    notes: list[str] = field(default_factory=list)
    arrival_offset_ns: int = 0  # stamps minus log times, when the stamps run on another clock
    out_of_order: dict[int, int] = field(default_factory=dict)  # sensor index -> messages dropped for their stamp
    derived: tuple[str, ...] = ()  # topics fused from memory (``extra_series``), not from the log
    covariance: dict[int, dict[tuple[str, str], int]] = field(default_factory=dict)  # prepare.covariance_counts
    flattened: str | None = None  # two_d_mode on inputs that left the plane (estimation.planarity): why
    derived_series: dict[str, rec.TimeSeries] = field(default_factory=dict, repr=False)  # of ``derived``
    _trace: rec.EstimateTrace | None = field(default=None, repr=False)
    _sums: dict[int, SensorSums] | None = field(default=None, repr=False)

    def trace(self) -> rec.EstimateTrace:
        """The state after every fused measurement (or timer prediction)."""
        if self._trace is None:
            self._trace = self._make_trace()
        return self._trace

    def _make_trace(self) -> rec.EstimateTrace:
        r, s = self.result, self.schedule
        ok = ~np.isnan(r.x[:, 0])
        sensor = np.where(s.kind == Event.MEASUREMENT, self.measurements.sensor[np.maximum(s.index, 0)], -1)
        part = np.where(s.kind == Event.MEASUREMENT, self.measurements.part[np.maximum(s.index, 0)], -1)
        out_rows = np.zeros(len(s), bool)
        out_rows[r.output_event] = True
        keep = np.flatnonzero(ok)
        k_of = np.cumsum(out_rows) - 1
        published = keep[out_rows[keep]]
        return rec.EstimateTrace(
            t_ns=r.t_ns[keep],
            state=r.x[keep],
            variance=r.p_diag[keep],
            sensor=sensor[keep],
            part=part[keep],
            published=out_rows[keep],
            pose_covariance=r.pose_cov[k_of[published]],
            twist_covariance=r.twist_cov[k_of[published]],
            sensor_names=tuple(s.name for s in self.config.sensors),
            world_frame=self.config.world,
            child_frame=self.config.base_link_frame_output or self.config.base_link_frame,
        )

    def final(self, start_ns: int | None = None) -> dict:
        """The last published state (what robot_localization's bag tests compare): ``t_ns`` / ``t`` the
        header stamp of the last fused measurement (ns / s on the stamps' clock, epoch time for a
        recording), ``t_from_start_s`` seconds since ``start_ns`` (the log's first message) when given."""
        x = self.result.final_x
        if x is None:  # both engines set it
            raise EstimationError("the EKF replay kept no final state")
        out = {"t": self.result.last_t_ns / 1e9, "t_ns": int(self.result.last_t_ns)}
        if start_ns is not None:
            out["t_from_start_s"] = (int(self.result.last_t_ns) - self.arrival_offset_ns - start_ns) / 1e9
        for i, name in enumerate(STATE_NAMES[:AX]):  # pose and velocities, not the accelerations
            out[name] = float(x[i])
        return out

    def n_published(self) -> int:
        """Rows of ``trace()`` the node would have published (``trace().published.sum()``, without
        making the trace)."""
        r = self.result
        out_rows = np.zeros(len(self.schedule), bool)
        out_rows[r.output_event] = True
        return int(np.count_nonzero(out_rows & ~np.isnan(r.x[:, 0])))

    @property
    def n_measurements(self) -> int:
        """Measurements that went to the filter (not those dropped in preparation)."""
        return int(np.count_nonzero(self.measurements.drop == DROP_NONE))

    def states(self) -> rec.StateSamples:
        """The planar state after every event: what the controller, the metrics and the views use."""
        tr = self.trace()
        x = tr.state
        return rec.StateSamples(
            source=f"fused ({self.config.source})",
            t_ns=tr.t_ns,
            x=x[:, 0],
            y=x[:, 1],
            theta=x[:, 5],
            v=x[:, 6],
            omega=x[:, 11],
            z=x[:, 2],
        )

    def published_rows(self) -> np.ndarray:
        """Rows of ``states`` the live node would have published (once per period of ``frequency``)."""
        return np.flatnonzero(self.trace().published)

    def covariance_xy(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t_ns, position (k, 2), its 2 x 2 covariance (k, 2, 2)) at each published row."""
        tr = self.trace()
        pub = self.published_rows()
        return tr.t_ns[pub], tr.state[pub, :2], tr.pose_covariance[:, :2, :2]

    def rejected(self) -> tuple[np.ndarray, list[str]]:
        """Stamps and input labels ("wheel odometry twist") of the measurements the gate rejected."""
        m, r = self.measurements, self.result
        rows = np.flatnonzero(r.status == Status.REJECTED)
        names = [s.display for s in self.config.sensors]
        return m.t_ns[rows], [f"{names[m.sensor[j]]} {PART_NAMES[m.part[j]]}" for j in rows]

    def residuals(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Per input part ("<sensor>_<part>"): stamps, the columns it measured (15 bools, without
        two_d_mode's pseudo-measurements), the innovations of those columns and the NIS, at each
        measurement the gate judged; in float32, for the views (the statistics use ``stat_sums``)."""
        m, r = self.measurements, self.result
        out = {}
        judged = _among(r.status, JUDGED)
        for i, sensor in enumerate(self.config.sensors):
            for p, pname in enumerate(PART_NAMES):
                rows = np.flatnonzero((m.sensor == i) & (m.part == p) & judged)
                if rows.size == 0:
                    continue
                measured = cast(np.ndarray, m.mask[rows].any(axis=0))  # (k, 15) reduced over k: an array
                if m.two_d[rows].any():
                    measured[list(TWO_D_INDICES)] = False
                innovation = r.innovation[rows]
                finite: np.ndarray = np.isfinite(innovation).any(axis=0)
                measured &= finite
                out[f"{sensor.display}_{pname}"] = (
                    m.t_ns[rows],
                    measured,
                    innovation[:, measured].astype(np.float32),
                    r.nis[rows].astype(np.float32),
                )
        return out

    def stat_sums(self) -> dict[int, SensorSums]:
        """The sums behind ``sensor_stats`` (sensor index -> ``SensorSums``): they add up over the
        batches of a windowed replay. Worked out once (the replay's notes and its summary both ask)."""
        if self._sums is None:
            self._sums = self._make_sums()
        return dict(self._sums)

    def _make_sums(self) -> dict[int, SensorSums]:
        m, r = self.measurements, self.result
        sums: dict[int, SensorSums] = {}
        for i, sensor in enumerate(self.config.sensors):
            if sensor.name not in self.topics:
                continue  # the log had no topic for it
            mine = m.sensor == i
            rows = mine & (m.drop == DROP_NONE)
            status = r.status[rows]
            parts = {}
            for p, pname in enumerate(PART_NAMES):
                sel = rows & (m.part == p)
                if not sel.any() and not (mine & (m.part == p)).any():
                    continue
                judged = _among(r.status[sel], JUDGED)
                innov = r.innovation[sel][judged]
                finite = np.isfinite(innov)
                nis = r.nis[sel][judged]
                parts[pname] = PartSums(
                    measurements=int(sel.sum()),
                    used=int(np.count_nonzero(_among(r.status[sel], FUSED))),
                    rejected=int(np.count_nonzero(r.status[sel] == Status.REJECTED)),
                    sq=(np.where(finite, innov, 0.0) ** 2).sum(axis=0),
                    n=finite.sum(axis=0),
                    nis=float(np.nansum(nis)),
                    nis_n=int(np.isfinite(nis).sum()),
                    dof=int(m.mask[sel].sum(axis=1)[judged].sum()),
                    judged=int(judged.sum()),
                )
            sums[i] = SensorSums(
                measurements=int(rows.sum()),
                used=int(np.count_nonzero(_among(status, FUSED))),
                rejected=int(np.count_nonzero(status == Status.REJECTED)),
                empty=int(np.count_nonzero(status == Status.EMPTY)),
                dropped=Dropped(
                    out_of_order=int(self.out_of_order.get(i, 0)),
                    non_finite=int(np.count_nonzero(mine & (m.drop == DROP_NON_FINITE))),
                    not_fused=int(np.count_nonzero(status == Status.PENDING)),
                ),
                non_finite_elements=int(m.nonfinite[mine].sum()),
                parts=parts,
                covariance=dict(self.covariance.get(i, {})),
            )
        return sums

    def sensor_stats(self) -> dict[str, SensorStats]:
        return sensor_stats_of(self.config, self.topics, self.stat_sums())


def _among(status: np.ndarray, codes: tuple[Status, ...]) -> np.ndarray:
    """``np.isin(status, codes)`` for a few codes: one comparison each (isin's set-up is most of its
    time on a window's rows, and the sums take it a dozen times a window)."""
    out: np.ndarray = status == codes[0]
    for code in codes[1:]:
        out |= status == code
    return out


def add_stat_sums(a: dict[int, SensorSums], b: dict[int, SensorSums]) -> dict[int, SensorSums]:
    """The sums of two batches together (``a``'s sensors first, then those only ``b`` has)."""
    out = dict(a)
    for i, e in b.items():
        out[i] = e if i not in out else out[i] + e
    return out


def sensor_stats_of(config: EkfConfig, topics: dict[str, str], sums: dict[int, SensorSums]) -> dict[str, SensorStats]:
    """Per sensor: measurements used, rejected and empty, those dropped before the filter by reason
    (``out_of_order``: messages stamped older than an earlier one of the topic, as the node's callbacks
    drop them; ``non_finite``: measurements with no finite element left; ``not_fused``: the timer
    emulation never reached their stamp) and the NaN/inf elements left out; per part the innovation RMS of each fused
    state, the mean NIS and the mean number of measured states (its expected value). Plain mappings
    (``SensorStats``): they go into ``summary.json`` and ``--json`` as they are."""
    stats: dict[str, SensorStats] = {}
    for i, entry in sums.items():
        sensor = config.sensors[i]
        out: SensorStats = {
            "label": sensor.display,
            "topic": topics.get(sensor.name),
            "measurements": entry.measurements,
            "used": entry.used,
            "rejected": entry.rejected,
            "empty": entry.empty,
            "dropped": dataclasses.asdict(entry.dropped),
            "non_finite_elements": entry.non_finite_elements,
            "parts": {},
            "covariance": {"not_provided": {}, "negative_variance": {}},
        }
        for (reason, name), n in sorted(entry.covariance.items()):
            out["covariance"].setdefault(reason, {})[name] = n
        for pname in PART_NAMES:
            part = entry.parts.get(pname)
            if part is None:
                continue
            rms = {STATE_NAMES[k]: float(np.sqrt(part.sq[k] / part.n[k])) for k in range(15) if part.n[k]}
            out["parts"][pname] = {
                "measurements": part.measurements,
                "used": part.used,
                "rejected": part.rejected,
                "innovation_rms": rms,
                "nis_mean": part.nis / part.nis_n if part.nis_n else None,
                "nis_dof_mean": part.dof / part.judged if part.judged else None,
            }
        stats[sensor.display] = out
    return stats


def describe_drops(sensor: SensorStats) -> str:
    """One input's ``sensor_stats`` entry: what preparation left out of it, by reason ("0": nothing)."""
    d = sensor.get("dropped") or {}
    words = {
        "out_of_order": "stamped older than an earlier message",
        "non_finite": "with nothing finite",
        "not_fused": "never fused",
    }
    parts = [f"{n} {words.get(k, k)}" for k, n in d.items() if n]
    if sensor.get("non_finite_elements"):
        parts.append(f"{sensor['non_finite_elements']} NaN/inf elements left out")
    return ", ".join(parts) or "0"


def drop_notes(
    config: EkfConfig, topics: dict[str, str], messages: dict[int, int], sums: dict[int, SensorSums]
) -> list[str]:
    """Notes on what preparation dropped (``messages``: sensor index -> messages its topic delivered):
    one per sensor, and a loud one where most of a topic's stamps go backwards."""
    notes = []
    for i, entry in sorted(sums.items()):
        sensor = config.sensors[i]
        what = f"{sensor.display} ({topics.get(sensor.name)})"
        late, total = entry.dropped.out_of_order, messages.get(i, 0)
        if late and total and late * 2 > total:
            notes.append(
                f"WARNING: {what}: {late} of {total} messages dropped because their header stamps go "
                "backwards (each older than an earlier message of the topic, which robot_localization "
                "drops); the fusion used the rest only (--time log orders by arrival instead)"
            )
        elif late:
            notes.append(
                f"{what}: {late} of {total} messages dropped, stamped older than an earlier message of "
                "the topic (as robot_localization drops them)"
            )
        void, elements = entry.dropped.non_finite, entry.non_finite_elements
        if elements:
            notes.append(
                f"{what}: {elements} NaN/inf measurement elements left out"
                + (f"; {void} measurements had nothing finite and were dropped" if void else "")
            )
        notes += _covariance_notes(what, entry.covariance, total)
        if entry.dropped.not_fused:
            notes.append(
                f"{what}: {entry.dropped.not_fused} measurements never fused (the timer emulation "
                "ended before their stamps)"
            )
    return notes


def _covariance_notes(what: str, counts: dict[tuple[str, str], int], total: int) -> list[str]:
    notes = []
    for (reason, part), n in sorted(counts.items(), key=lambda kv: (kv[0][0] != "not_provided", kv[0])):
        if reason == INITIAL_NEGATIVE:
            notes.append(
                f"{what}: the measurement that initialized the filter had a negative variance for {part}; "
                "P took the configured initial_estimate_covariance there (robot_localization copies it as it is)"
            )
        elif reason == "zero_quaternion":
            notes.append(
                f"{what}: all-zero orientation quaternion on {n} of {total} messages; taken as identity "
                "(yaw 0), as robot_localization does (its diagnostic: invalid orientation quaternion)"
            )
        elif reason == "not_provided":
            notes.append(
                f"{what}: {part}_covariance[0] = -1 (REP 145: not provided) on {n} of {total} messages; "
                + ("that part is not fused" if n == total else "that part of those messages is not fused")
            )
        else:
            field_name = (
                f"{part}_covariance"
                if part in ("orientation", "angular_velocity", "linear_acceleration")
                else (f"{part} covariance")
            )
            notes.append(
                f"{what}: negative variance on the diagonal of {field_name} on {n} of {total} messages; "
                "treated as its absolute value (at least 1e-9) in the updates, as robot_localization's EKF "
                "does"
            )
    return notes


KIND_OF_TYPE: dict[str, SensorKind] = {
    "nav_msgs/msg/Odometry": "odom",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/TwistWithCovarianceStamped": "twist",
    "sensor_msgs/msg/Imu": "imu",
}

Resolved = list[tuple[int, SensorConfig, str]]  # (index in the config, the sensor, its topic)


def with_kind(sensor: SensorConfig, topic: str, msgtype: str, path: str | Path | None = None) -> SensorConfig:
    """A sensor of type "auto" (native configs, presets) takes its kind from the topic's type."""
    if sensor.kind != "auto":
        return sensor
    kind = KIND_OF_TYPE.get(msgtype)
    if kind is None:
        raise ConfigError(f"{sensor.display}: {topic} is {msgtype}, which no EKF input takes", path=path)
    return dataclasses.replace(sensor, kind=kind)


def control_inputs(cfg: EkfConfig, commands: rec.TwistSamples, schedule: Schedule, clock_offset: int) -> ControlInputs:
    """The command in force at each event: the latest cmd_vel received no more than control_timeout
    before it (robot_localization times commands by their arrival), else zeros. ``commands``: the
    command topic read in log time."""
    c = cfg.control
    t_cmd = commands.log_ns + clock_offset
    values = np.concatenate([commands.linear, commands.angular], axis=1)
    j = np.searchsorted(t_cmd, schedule.t_ns, side="right") - 1
    command = np.zeros((len(schedule), 6))
    valid = j >= 0
    age = np.where(valid, schedule.t_ns - t_cmd[np.maximum(j, 0)], np.iinfo(np.int64).max)
    fresh = valid & (age < round(c.timeout * 1e9))
    command[fresh] = values[j[fresh]]
    return ControlInputs(
        command,
        np.asarray(c.config, bool),
        np.asarray(c.acceleration_limits),
        np.asarray(c.acceleration_gains),
        np.asarray(c.deceleration_limits),
        np.asarray(c.deceleration_gains),
    )


def check_engine(engine: str) -> None:
    """A ``UsageError`` for an engine that is not one of ``ENGINES``."""
    if engine not in ENGINES:
        raise UsageError(f"`engine` {engine!r}: choose fast or filterpy")


def replay_ekf(
    cfg: EkfConfig,
    resolved: Resolved,
    series: dict[str, rec.TimeSeries],
    frames: Frames,
    *,
    engine: Engine = "fast",
    commands: rec.TwistSamples | None = None,
    faults: Sequence[faults_mod.Fault] = (),
    roles: RoleMap | None = None,
    start_ns: int = 0,
    notes: Sequence[str] = (),
    derived: Sequence[str] = (),
    started: float | None = None,
) -> EkfRun:
    """The whole-log replay over records: ``cfg`` with its sensors' kinds resolved, ``resolved`` the
    (index, sensor, topic) the inputs feed, ``series`` those topics' records, ``frames`` the transforms,
    ``commands`` the command topic (log time) when use_control is on; ``faults`` are applied to copies
    of the series (``roles`` and ``start_ns``, the log's first message, place them); ``notes`` on the
    resolution; ``derived`` the topics that came from memory, not the log; ``started`` the
    ``perf_counter`` the run's time counts from (the reads before it included)."""
    check_engine(engine)
    start = time.perf_counter() if started is None else started
    topics = sorted({t for _i, _s, t in resolved})
    fused: dict[str, set[str]] = {}
    for _i, s, t in resolved:
        fused.setdefault(t, set()).update(n for n, on in zip(STATE_NAMES, s.update_vector, strict=True) if on)
    series = faults_mod.apply(
        faults,
        series,
        {s.name: t for _i, s, t in resolved},
        roles or RoleMap({}, {}),
        start_ns,
        labels={s.label: s.name for _i, s, _t in resolved if s.label},
        fused=fused,
    )
    parts: list[Measurements] = []
    for i, sensor, topic in resolved:
        parts += prepare_sensor(series[topic], sensor, i, cfg, frames)
    meas = Measurements.concat(parts)
    out_of_order = {i: len(series[t]) - len(_arrival_keep(series[t])) for i, _s, t in resolved}
    # Arrival (log) times on the stamps' clock, for the timer: only shifted when the stamps are another
    # clock (sim or boot time), so that the recorded latencies stay.
    gap = clock.median_ns(meas.t_ns - meas.log_ns) if len(meas) else 0
    arrival_offset = gap if abs(gap) > clock.DOMAIN_TOLERANCE_NS else 0
    schedule = timer_order(meas, cfg, arrival_offset) if cfg.emulate_timer else stamp_order(meas, cfg)
    control = None
    if cfg.control.enabled:
        if commands is None:
            raise ConfigError(f"use_control: no command series for {cfg.control.topic}")
        offsets = [off for s in series.values() if (off := clock.offset_ns(s)) is not None]
        offset = offsets[0] if offsets else 0  # commands arrive on log time; stamps may be another clock
        control = control_inputs(cfg, commands, schedule, offset)
    inputs = ProcessInputs(
        x0=np.asarray(cfg.initial_state, float),
        P0=np.asarray(cfg.initial_estimate_covariance, float),
        Q=np.asarray(cfg.process_noise_covariance, float),
        dynamic_q=cfg.dynamic_process_noise_covariance,
        gravity=cfg.gravitational_acceleration,
        control=control,
    )
    meas, initial = initial_variance_fix(meas, schedule, inputs)
    if engine == "fast":
        from ddr_replay.estimation import engine_fast

        result = engine_fast.run(meas, schedule, inputs)
    else:
        from ddr_replay.estimation import engine_filterpy

        result = engine_filterpy.run(meas, schedule, inputs)
    run = EkfRun(
        cfg,
        {s.name: t for _i, s, t in resolved},
        meas,
        schedule,
        result,
        engine,
        time.perf_counter() - start,
        list(cfg.notes) + list(notes),
        arrival_offset,
        out_of_order=out_of_order,
        derived=tuple(t for t in topics if t in set(derived)),
        covariance={i: {**covariance_counts(series[t], s), **initial.get(i, {})} for i, s, t in resolved},
    )
    run.notes += drop_notes(cfg, run.topics, {i: len(series[t]) for i, _s, t in resolved}, run.stat_sums())
    if cfg.two_d_mode:
        from ddr_replay.estimation.planarity import Tilt

        tilt = Tilt()
        for topic in topics:
            tilt.add(topic, series[topic], frames)
        run.flattened = tilt.note()
        if run.flattened is not None:
            run.notes.append(run.flattened)
    return run
