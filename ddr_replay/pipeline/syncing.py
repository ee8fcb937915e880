"""sync: each sensor's time offset against the wheel odometry, from the log (ddr_replay.estimation.delays).

Every topic that sees the robot turn is compared: a gyro (Imu), a twist (Odometry, TwistStamped), or
poses where there is no twist (Odometry with an all-zero twist, PoseStamped, a TF chain
``/tf:PARENT.CHILD``), differentiated. Per topic also the receive latency (log time minus header
stamp) and the clock its header stamps are in.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import TopicError, UsageError
from ddr_replay.estimation import delays
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.pipeline.common import log_roles

# run --sync applies an offset this many standard errors from zero, or more: Student's t quantile for
# the jackknife's BLOCKS - 1 = 9 degrees of freedom at the two-sided 99.73 % of a normal's 3 sigma
# (scipy.stats.t.ppf(0.99865, 9)). At 2 standard errors a topic in sync was moved by noise in 7.7 % of
# logs (the t distribution's tail), at 3 in 1.5 %; here in 0.27 %.
SIGNIFICANT = 4.09
RATE_TYPES = (
    "sensor_msgs/msg/Imu",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/TwistWithCovarianceStamped",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
)


def yaw_rate(series: rec.TimeSeries, base_ns: int, *, prefer_poses: bool = False) -> delays.YawRate:
    """The yaw rate a record carries: gyro or twist z where there is one, else its poses differentiated.

    ``prefer_poses`` (the reference, a wheel odometry): an Odometry's poses differentiated even where
    it has a twist, as long as its heading moves. A twist is the rate at the sampling instant: at
    the odometry's 20 Hz it aliases whatever changes at 20 Hz or faster (a controller's command
    steps, locked to the odometry's clock, move its apparent time by about a millisecond either
    way, depending on the phase), and it carries the wheels' noise. Two dead-reckoned poses hold
    the rate integrated on board between them: their difference is its mean over the interval,
    centred on the midpoint (nothing aliased), and nearly noise-free."""
    t = (series.t_ns - base_ns) / 1e9
    if isinstance(series, rec.ImuSamples):
        return delays.rate_signal(t, series.angular_velocity[:, 2], "gyro")
    if isinstance(series, rec.TwistSamples):
        return delays.rate_signal(t, series.angular[:, 2], "twist")
    if isinstance(series, rec.OdometrySamples):
        if prefer_poses:
            poses = delays.rate_from_poses(t, delays.yaw_from_quaternions(series.orientation))
            if len(poses) >= 10 and np.any(poses.rate != 0):
                return poses
        w = series.angular_velocity[:, 2]
        if np.any(np.isfinite(w) & (w != 0)):
            return delays.rate_signal(t, w, "twist")
        return delays.rate_from_poses(t, delays.yaw_from_quaternions(series.orientation))
    if isinstance(series, rec.PoseSamples):
        return delays.rate_from_poses(t, delays.yaw_from_quaternions(series.orientation))
    raise TopicError(
        f"{series.topic} is {series.msgtype}: sync needs an angular rate (Imu, Odometry, TwistStamped) "
        "or poses (PoseStamped, a TF chain /tf:PARENT.CHILD)"
    )


def _stamps(series: rec.TimeSeries) -> dict:
    """Receive latency (log time - header stamp) and the clock domain of the header stamps."""
    from ddr_replay.logs import clock

    stamped = series.header_ns != 0
    if not np.any(stamped):
        return {"latency_s": {"median": None, "p95": None}, "clock": "none: no header stamps (log time)"}
    lat = (series.log_ns[stamped] - series.header_ns[stamped]) / 1e9
    note = clock.domain_note(clock.median_ns(series.header_ns[stamped] - series.log_ns[stamped]))
    return {
        "latency_s": {"median": round(float(np.median(lat)), 6), "p95": round(float(np.percentile(lat, 95)), 6)},
        "clock": "log" if note is None else f"other: {note}; compared through log times",
    }


def _tf_series(log: Log, spec: str, parent: str, child: str, topic: str) -> rec.PoseSamples:
    from ddr_replay.pipeline.evaluating import tf_chain

    t_ns, trans, rot = tf_chain(log, topic, parent, child)
    raw = log.read(topic)
    return rec.PoseSamples(
        topic=spec,
        msgtype=raw.msgtype,
        time_source="header",
        t_ns=t_ns,
        header_ns=t_ns.copy(),
        log_ns=t_ns.copy(),
        frame_id=np.full(t_ns.size, parent, dtype=object),
        position=trans,
        orientation=rot,
        covariance=np.zeros((t_ns.size, 6, 6)),
    )


def candidate_topics(log: Log) -> list[str]:
    types = log.topic_types()
    return [name for name, msgtype in types.items() if msgtype in RATE_TYPES]


def estimate(
    log: Log,
    *,
    reference: str | None = None,
    topics: Sequence[str] = (),
    max_offset: float = delays.DEFAULT_MAX_OFFSET_S,
    roles: dict[str, str] | None = None,
) -> dict:
    """The JSON object ``ddr-replay sync --json`` prints, for an open log."""
    from ddr_replay.checks import option
    from ddr_replay.pipeline.evaluating import parse_tf_source

    option(max_offset, "`max_offset`", low=0.01, high=5.0)
    if reference is None:
        reference = log_roles(log, roles=roles).get("wheel_odom")
        if reference is None:
            raise UsageError("no wheel odometry in this log: name the reference topic with `reference`")
    wanted = list(dict.fromkeys(topics)) if topics else [t for t in candidate_topics(log) if t != reference]
    wanted = [t for t in wanted if t != reference]
    tf_specs = {spec: parse_tf_source(spec) for spec in [reference, *wanted]}
    plain = [s for s, tf in tf_specs.items() if tf is None]
    for name in plain:
        if log.msgtype(name) not in RATE_TYPES:
            raise TopicError(
                f"{name} is {log.msgtype(name)}: sync needs an angular rate (Imu, Odometry, TwistStamped) "
                "or poses (PoseStamped, a TF chain /tf:PARENT.CHILD)",
                path=log.path,
            )
    series = log.read_many(plain) if plain else {}
    for spec, tf in tf_specs.items():
        if tf is not None:
            series[spec] = _tf_series(log, spec, tf[1], tf[2], tf[0])
    ref = series[reference]
    if len(ref) < 2:
        raise TopicError(f"reference {reference} holds {len(ref)} messages", path=log.path)
    base = int(ref.t_ns[0])
    ref_rate = yaw_rate(ref, base, prefer_poses=True)
    ref_tf = tf_specs[reference]
    rows = [
        {
            "topic": reference,
            "type": ref.msgtype,
            "offset_s": 0.0,
            "std_s": 0.0,
            "correlation": 1.0,
            "observable": True,
            "method": ref_rate.method,
            "reference": True,
            "reason": "the reference",
            "messages": len(ref),
            **_stamps(log.read(ref_tf[0]) if ref_tf else ref),
        }
    ]
    for name in wanted:
        s = series[name]
        rate = yaw_rate(s, base)
        est = delays.estimate_offset(ref_rate, rate, max_offset=max_offset)
        tf_spec = tf_specs[name]
        stamp_source = log.read(tf_spec[0]) if tf_spec else s
        rows.append(
            {
                "topic": name,
                "type": s.msgtype,
                **est.to_json(),
                "method": rate.method,
                "messages": len(s),
                **_stamps(stamp_source),
            }
        )
    return {
        "log": str(log.path),
        "reference": reference,
        "max_offset_s": max_offset,
        "thresholds": {
            "min_rate_std": delays.MIN_RATE_STD,
            "min_correlation": delays.MIN_CORRELATION,
            "max_second_peak_ratio": delays.MAX_SECOND_PEAK,
            "max_std_s": delays.MAX_STD_S,
            "band_pass_s": [delays.SMOOTH_S, delays.TREND_S],
            "grid_s": delays.GRID_S,
        },
        "topics": rows,
    }


def sync(
    path: str | Path,
    *,
    reference: str | None = None,
    topics: Sequence[str] = (),
    max_offset: float = delays.DEFAULT_MAX_OFFSET_S,
    roles: dict[str, str] | None = None,
    options: ReadOptions | None = None,
) -> dict:
    """``ddr-replay sync LOG``: open the log and estimate every sensor's offset."""
    with open_log(Path(path), options) as log:
        return estimate(log, reference=reference, topics=topics, max_offset=max_offset, roles=roles)


def observable_offsets(result: dict, *, skip: Sequence[str] = ()) -> tuple[tuple[str, float], ...]:
    """The offsets ``run --sync`` applies: observable, at least ``SIGNIFICANT`` standard errors from
    zero (a sensor in sync is left alone rather than moved by noise), not the reference's nor those of
    ``skip`` (the ground truth: moving the yardstick would move the measurement). TF chains apply to
    their topic. Marks each row of ``result`` with ``applied``."""
    from ddr_replay.logs.offsets import topic_of

    out = []
    for r in result["topics"]:
        use = (
            r["observable"]
            and not r.get("reference")
            and r["offset_s"] is not None
            and r["topic"] not in skip
            and abs(r["offset_s"]) >= SIGNIFICANT * (r["std_s"] or 0.0)
        )
        r["applied"] = bool(use)
        if use:
            out.append((topic_of(r["topic"]), float(r["offset_s"])))
    return tuple(out)
