"""What the EKF reads from a log: the pipeline resolves the configured sensors to the log's topics,
reads their series, the transforms and the commands, and hands those records to ``estimation/``
(``replay_ekf``, the whole-log replay; ``WindowedEkf``, the bounded-memory one)."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import ConfigError
from ddr_replay.estimation import faults as faults_mod
from ddr_replay.estimation.prepare import Frames
from ddr_replay.estimation.replay import EkfRun, Engine, Resolved, check_engine, replay_ekf, with_kind
from ddr_replay.estimation.windowed import FusedRun, WindowedEkf
from ddr_replay.logs.log import Log
from ddr_replay.records import RoleMap, TimeSource
from ddr_replay.scenario.ekf_config import EkfConfig
from ddr_replay.transforms import TransformBuffer

log = logging.getLogger("ddr_replay")


def resolve_topics(cfg: EkfConfig, log_: Log, roles: RoleMap, extra=None) -> tuple[Resolved, list[str]]:
    """(index, sensor, topic) of the sensors this log can feed, and notes on those it cannot.
    ``extra``: in-memory series by topic name (derived ones, e.g. lidar odometry from the scans)."""
    resolved, notes = _resolve(cfg, log_, roles)
    out = []
    for i, s, t in resolved:
        msgtype = extra[t].msgtype if extra and t in extra else (log_.msgtype(t) if s.kind == "auto" else "")
        out.append((i, with_kind(s, t, msgtype, log_.path), t))
    return out, notes


def _resolve(cfg: EkfConfig, log_: Log, roles: RoleMap) -> tuple[Resolved, list[str]]:
    names = log_.topic_names
    resolved, notes = [], []
    for i, sensor in enumerate(cfg.sensors):
        topic = sensor.topic
        if topic.startswith("role:"):
            role = topic[5:]
            found = roles.get(role)
            if found is None:
                notes.append(
                    f"{sensor.display}: the log has no {role} topic; sensor skipped (set it with --role {role}=TOPIC)"
                )
                continue
            resolved.append((i, sensor, found))
            continue
        if topic in names:
            resolved.append((i, sensor, topic))
            continue
        rooted = "/" + topic.lstrip("/")
        suffix = [n for n in names if n.endswith(rooted)]
        if rooted in names:
            resolved.append((i, sensor, rooted))
        elif len(suffix) == 1:
            notes.append(f"{sensor.name}: topic {topic} read as {suffix[0]}")
            resolved.append((i, sensor, suffix[0]))
        else:
            raise ConfigError(
                f"{sensor.name}: topic {topic} is not in the log (topics: {', '.join(names)})", path=log_.path
            )
    return resolved, notes


def resolved_config(cfg: EkfConfig, log_: Log, roles: RoleMap, extra=None) -> tuple[EkfConfig, Resolved, list[str]]:
    """The configuration with each sensor's kind taken from its topic, the (index, sensor, topic) the
    log can feed, and notes on the sensors it cannot."""
    resolved, notes = resolve_topics(cfg, log_, roles, extra)
    for note in list(cfg.notes) + notes:
        log.info("%s", note)
    if not resolved:
        wanted = ", ".join(
            f"{s.display} (role {s.topic[5:]})" if s.topic.startswith("role:") else f"{s.display} ({s.topic})"
            for s in cfg.sensors
        )
        raise ConfigError(
            f"no configured sensor has a topic in this log: the EKF's sensors are {wanted or 'none'}; set a role "
            "with --role ROLE=TOPIC (`ddr-replay info LOG` lists the topics and the roles found)",
            path=log_.path,
        )
    sensors = list(cfg.sensors)
    for i, sensor, _t in resolved:
        sensors[i] = sensor
    return dataclasses.replace(cfg, sensors=tuple(sensors)), resolved, notes


def read_commands(cfg: EkfConfig, log_: Log, roles: RoleMap) -> rec.TwistSamples:
    """The command topic of use_control, in log time (robot_localization times commands by arrival)."""
    c = cfg.control
    topic = roles.get(c.topic[5:]) if c.topic.startswith("role:") else c.topic
    if topic is None or topic not in log_.topic_names:
        raise ConfigError(f"use_control: no command topic {c.topic} in the log", path=log_.path)
    cmd = log_.read(topic, time="log")
    if not isinstance(cmd, rec.TwistSamples):
        raise ConfigError(f"use_control: {topic} is {cmd.msgtype}, not a Twist", path=log_.path)
    return cmd


def frames_of(log_: Log, cfg: EkfConfig, static_tfs: Sequence[tuple[str, str, np.ndarray, np.ndarray]] = ()) -> Frames:
    """Static transforms first; the dynamic /tf is read only if a sensor frame needs it."""

    def with_user_tfs(buffer: TransformBuffer) -> TransformBuffer:
        for parent, child, t, q in static_tfs:
            buffer.set_static(parent, child, t, q)
        return buffer

    tf = with_user_tfs(TransformBuffer(log_.transforms(time="log", static_only=True)))
    return Frames(tf, cfg.base_link_frame, dynamic=lambda: with_user_tfs(TransformBuffer(log_.transforms(time="log"))))


def run_ekf(
    log_: Log,
    cfg: EkfConfig,
    *,
    engine: Engine = "fast",
    roles: RoleMap | None = None,
    static_tfs: Sequence[tuple[str, str, np.ndarray, np.ndarray]] = (),
    faults: Sequence[faults_mod.Fault] = (),
    time_source: TimeSource = "header",
    extra_series: dict[str, rec.TimeSeries] | None = None,
) -> EkfRun:
    """The whole-log EKF replay of ``log_``: resolve, read, ``estimation.replay_ekf``.
    ``extra_series``: in-memory series (by a topic name the roles point to) fused as if the log had them."""
    check_engine(engine)
    start = time.perf_counter()
    if roles is None:
        from ddr_replay.pipeline.common import log_roles

        roles = log_roles(log_)
    extra = dict(extra_series or {})
    cfg, resolved, notes = resolved_config(cfg, log_, roles, extra)
    topics = sorted({t for _i, _s, t in resolved})
    series = {
        **log_.read_many([t for t in topics if t not in extra], time=time_source),
        **{t: extra[t] for t in topics if t in extra},
    }
    frames = frames_of(log_, cfg, static_tfs)
    commands = read_commands(cfg, log_, roles) if cfg.control.enabled else None
    run = replay_ekf(
        cfg,
        resolved,
        series,
        frames,
        engine=engine,
        commands=commands,
        faults=faults,
        roles=roles,
        start_ns=log_.quick_summary()[1] or 0,
        notes=notes,
        derived=[t for t in topics if t in extra],
        started=start,
    )
    run.derived_series = {t: extra[t] for t in run.derived}  # judged as sources where the log has none
    return run


def windowed_ekf(
    log_: Log,
    cfg: EkfConfig,
    *,
    roles: RoleMap,
    engine: Engine = "fast",
    static_tfs: Sequence[tuple[str, str, np.ndarray, np.ndarray]] = (),
) -> WindowedEkf:
    """The bounded-memory replay of ``log_``, ready to be fed its windows (``Log.windows``)."""
    cfg, resolved, notes = resolved_config(cfg, log_, roles)
    frames = frames_of(log_, cfg, static_tfs)
    return WindowedEkf(cfg, resolved, frames, log_.message_counts(), notes=notes, engine=engine)


def run_ekf_windowed(
    log_: Log,
    cfg: EkfConfig,
    *,
    roles: RoleMap,
    engine: Engine = "fast",
    seconds: float = 30.0,
    on_trace: Callable[[rec.EstimateTrace], None] | None = None,
) -> FusedRun:
    """The windowed replay of ``log_`` on its own (the run pipeline feeds its windows itself, so that
    one pass serves every stage)."""
    ekf = windowed_ekf(log_, cfg, roles=roles, engine=engine)
    run = FusedRun(ekf, on_trace)
    for window in log_.windows(ekf.sensor_topics, seconds=seconds):
        run.add(ekf.feed(window))
    run.add(ekf.finish())
    return run
