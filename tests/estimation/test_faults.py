"""What-if faults: each against the effect it must have on the fused estimate."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.errors import UsageError
from ddr_replay.estimation.faults import parse_fault
from tests.estimation.synth import config, odom_stream, rl_yaml, write


@pytest.fixture
def wheel_and_vo(tmp_path):
    t = np.arange(0, 20.0001, 0.05)
    x = 0.2 * t
    log = write(
        tmp_path / "log",
        {
            "/odom": odom_stream(t, vx=0.2, twist_cov=np.diag([1e-4] * 6).reshape(-1)),
            "/vo": odom_stream(t[::2], x=x[::2], y=0.0, yaw=0.0, pose_cov=np.diag([1e-4] * 6).reshape(-1)),
        },
    )
    return tmp_path, log


def run(tmp_path, log, body, faults=()):
    cfg = rl_yaml(tmp_path / f"ekf{len(list(tmp_path.glob('ekf*.yaml')))}.yaml", body)
    return pipeline.ekf(log, config=cfg, faults=faults)


def test_parse():
    assert parse_fault("vo:drop:20-35,50-60").windows == ((20.0, 35.0), (50.0, 60.0))
    assert parse_fault("wheel:bias:vx=0.1@5-10").values == (("vx", 0.1),)
    assert parse_fault("vo:jump:30:0.5,-0.2,0.3").jump == (0.5, -0.2, 0.3)
    for bad, msg in [
        ("vo:explode:1", "KIND one of"),
        ("vo:drop:35-20", "START-END"),
        ("vo:bias:speed=1", "unknown field"),
        ("vo", "SENSOR:KIND:ARGS"),
    ]:
        with pytest.raises(UsageError, match=msg):
            parse_fault(bad)


def test_drop_removes_the_window(wheel_and_vo):
    tmp, log = wheel_and_vo
    body = f"odom0: /vo\nodom0_config: {config(['x', 'y'])}"
    whole = run(tmp, log, body)["sensors"]["odom0"]["measurements"]
    dropped = run(tmp, log, body, ["odom0:drop:5-10"])["sensors"]["odom0"]["measurements"]
    # VO at 10 Hz, logged 1 ms after its stamps like the first message of the log: the messages at
    # 5.0, 5.1, ..., 10.0 s fall in the (closed) window.
    assert whole - dropped == 51


def test_bias_integrates_into_drift(wheel_and_vo):
    tmp, log = wheel_and_vo
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}"
    clean = run(tmp, log, body)["final"]["x"]
    biased = run(tmp, log, body, ["odom0:bias:vx=0.05"])["final"]["x"]
    assert biased - clean == pytest.approx(0.05 * 20.0, abs=1e-6)


def test_noise_is_seeded(wheel_and_vo):
    tmp, log = wheel_and_vo
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}"
    a = run(tmp, log, body, ["wheel:noise:0.05"])["final"]["x"]
    b = run(tmp, log, body, ["wheel:noise:0.05"])["final"]["x"]
    assert a == b and a != run(tmp, log, body)["final"]["x"]


def test_inflated_sensor_is_blended_out(wheel_and_vo):
    tmp, log = wheel_and_vo
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}\nodom1: /vo\nodom1_config: {config(['x'])}"
    # A VO bias of +1 m pulls x toward it ... unless VO's covariance is inflated out of the fusion.
    pulled = run(tmp, log, body, ["odom1:bias:x=1.0"])["final"]["x"]
    blended = run(tmp, log, body, ["odom1:bias:x=1.0", "odom1:inflate:1e8"])["final"]["x"]
    assert pulled > 0.2 * 20 + 0.9
    assert blended == pytest.approx(0.2 * 20, abs=0.01)


@pytest.mark.parametrize("differential", [False, True])
def test_vo_reinitialisation_jump(wheel_and_vo, differential):
    """The paper's case: VO jumps on map re-initialisation (with inflated covariance for a moment).
    Fused as differential data the jump is one velocity sample it can blend out; fused as absolute
    poses, the estimate follows VO's new map."""
    tmp, log = wheel_and_vo
    body = (
        f"odom0: /odom\nodom0_config: {config(['vx'])}\n"
        f"odom1: /vo\nodom1_config: {config(['x', 'y'])}\nodom1_differential: {str(differential).lower()}"
    )
    x = run(tmp, log, body, ["odom1:jump:10:1.0,0.0,0.0", "odom1:inflate:1e6@9.95-10.15"])["final"]["x"]
    if differential:
        assert x == pytest.approx(0.2 * 20, abs=0.02)
    else:
        assert x == pytest.approx(0.2 * 20 + 1.0, abs=0.02)


def test_unknown_fault_sensor(wheel_and_vo):
    tmp, log = wheel_and_vo
    with pytest.raises(UsageError, match="no fused sensor 'lidar'"):
        run(tmp, log, f"odom0: /odom\nodom0_config: {config(['vx'])}", ["lidar:drop:1-2"])
