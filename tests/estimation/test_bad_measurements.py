"""NaN and inf in the inputs: both engines leave out each non-finite measurement element (a value, or
one whose covariance row holds a NaN/inf), identically, and count what they left out; header stamps
that go backwards are dropped as robot_localization drops them, counted and said."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay.estimation.codes import EVENT_MEASUREMENT, STATUS_INITIALIZED
from ddr_replay.estimation.engine_common import ProcessInputs
from ddr_replay.estimation.measurement import DROP_NON_FINITE, Measurements
from ddr_replay.estimation.prepare import prepare_sensor
from ddr_replay.estimation.schedule import stamp_order
from ddr_replay.logs import open_log
from ddr_replay.pipeline import log_roles
from ddr_replay.pipeline.estimating import frames_of, resolved_config, run_ekf
from ddr_replay.scenario.robot_localization import load_robot_localization
from tests.estimation.synth import COV6, T0, config, factory, imu_stream, odom_stream, rl_yaml, write

pytestmark = pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
NAN, INF = float("nan"), float("inf")
T_ODOM = np.arange(0.0, 8.0, 0.05)
T_IMU = np.arange(0.0, 8.0, 0.02)
BODY = "\n".join(
    [
        "frequency: 20.0",
        "two_d_mode: true",
        "odom0: /odom",
        f"odom0_config: {config(['x', 'y', 'yaw', 'vx', 'vyaw'])}",
        "imu0: /imu",
        f"imu0_config: {config(['vyaw', 'ax'])}",
        "imu0_remove_gravitational_acceleration: true",
    ]
)


def _truth():
    x, yaw = 0.2 * T_ODOM, 0.1 * T_ODOM
    return dict(x=x, y=0.01 * T_ODOM, yaw=yaw, vx=np.full(T_ODOM.size, 0.2), vyaw=np.full(T_ODOM.size, 0.1))


def _log(path, odom_edits=None, imu_edits=None, inf_cov_at=None, skip_odom=(), skip_imu=()):
    """odom_edits: {field: {index: value}}; imu_edits: {"wz"|"ax": {index: value}}."""
    v = {k: a.copy() for k, a in _truth().items()}
    for name, changes in (odom_edits or {}).items():
        for i, value in changes.items():
            v[name][i] = value
    odom = odom_stream(T_ODOM, **v)
    if inf_cov_at is not None:  # one message whose x variance is inf
        cov = COV6.copy()
        cov[0] = INF
        stamp = T0 + round(T_ODOM[inf_cov_at] * 1e9)
        odom[inf_cov_at] = (
            odom[inf_cov_at][0],
            factory().odometry_2d(
                stamp,
                v["x"][inf_cov_at],
                v["y"][inf_cov_at],
                v["yaw"][inf_cov_at],
                v["vx"][inf_cov_at],
                v["vyaw"][inf_cov_at],
                pose_covariance=cov,
                twist_covariance=COV6,
            ),
            "nav_msgs/msg/Odometry",
        )
    wz = np.full(T_IMU.size, 0.1)
    accel = np.tile([0.02, 0.0, 9.80665], (T_IMU.size, 1))
    for i, value in (imu_edits or {}).get("wz", {}).items():
        wz[i] = value
    for i, value in (imu_edits or {}).get("ax", {}).items():
        accel[i, 0] = value
    imu = imu_stream(T_IMU, wz=wz, accel=accel)
    odom = [m for i, m in enumerate(odom) if i not in skip_odom]
    imu = [m for i, m in enumerate(imu) if i not in skip_imu]
    return write(path, {"/odom": odom, "/imu": imu}, static_tf=[("base_link", "imu_link", (0.0, 0.0, 0.0), (0, 0, 0))])


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    return load_robot_localization(rl_yaml(tmp_path_factory.mktemp("cfg") / "ekf.yaml", BODY))


# (sensor 0 = odom0, 1 = imu0; part 0 pose, 1 twist, 2 acceleration; message; elements left out or None: all)
DIRTY = {
    "odom_edits": {
        "x": {20: NAN, 60: NAN},
        "y": {60: NAN},
        "yaw": {40: INF, 60: NAN},
        "vx": {80: INF, 100: NAN},
        "vyaw": {100: NAN},
    },
    "imu_edits": {"wz": {30: NAN}, "ax": {50: INF}},
    "inf_cov_at": 120,
}
ABSENT = [
    (0, 0, 20, [0]),
    (0, 0, 40, [5]),
    (0, 0, 60, None),
    (0, 1, 80, [6]),
    (0, 1, 100, None),
    (0, 0, 120, [0]),
    (1, 1, 30, None),
    (1, 2, 50, None),
]


def _reference(path, cfg, engine):
    """The clean log's measurements with the dirty elements taken out by hand, through the engine."""
    from ddr_replay.estimation import engine_fast, engine_filterpy

    with open_log(path) as log:
        c, resolved, _ = resolved_config(cfg, log, log_roles(log))
        series = log.read_many(sorted({t for _i, _s, t in resolved}))
        frames = frames_of(log, c)
        meas = Measurements.concat([m for i, s, t in resolved for m in prepare_sensor(series[t], s, i, c, frames)])
    for sensor, part, seq, elements in ABSENT:
        (row,) = np.flatnonzero((meas.sensor == sensor) & (meas.part == part) & (meas.seq == seq))
        if elements is None:
            meas.drop[row] = DROP_NON_FINITE
        else:
            meas.mask[row, elements] = False
    schedule = stamp_order(meas, c)
    inputs = ProcessInputs(
        x0=np.asarray(c.initial_state, float),
        P0=np.asarray(c.initial_estimate_covariance, float),
        Q=np.asarray(c.process_noise_covariance, float),
        dynamic_q=c.dynamic_process_noise_covariance,
        gravity=c.gravitational_acceleration,
    )
    return (engine_fast if engine == "fast" else engine_filterpy).run(meas, schedule, inputs)


def test_non_finite_elements_are_left_out_identically(tmp_path, cfg):
    dirty = _log(tmp_path / "dirty", **DIRTY)
    clean = _log(tmp_path / "clean")
    runs = {}
    with open_log(dirty) as log:
        for engine in ("fast", "filterpy"):
            runs[engine] = run_ekf(log, cfg, engine=engine)
    for engine, run in runs.items():
        ref = _reference(clean, cfg, engine)
        assert np.isfinite(run.result.x).all() and np.isfinite(run.result.final_x).all(), engine
        np.testing.assert_allclose(run.result.x, ref.x, rtol=0, atol=1e-9, err_msg=engine)
        np.testing.assert_allclose(run.result.p_diag, ref.p_diag, rtol=1e-9, atol=1e-15, err_msg=engine)
    np.testing.assert_allclose(runs["fast"].result.x, runs["filterpy"].result.x, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(runs["fast"].result.status, runs["filterpy"].result.status)
    stats = runs["fast"].sensor_stats()
    odom, imu = stats["odom0"], stats["imu0"]
    assert odom["non_finite_elements"] == 1 + 1 + 3 + 1 + 2 + 1
    assert odom["dropped"] == {"out_of_order": 0, "non_finite": 2, "not_fused": 0}
    assert imu["non_finite_elements"] == 2
    assert imu["dropped"] == {"out_of_order": 0, "non_finite": 2, "not_fused": 0}
    assert odom["measurements"] == 2 * T_ODOM.size - 2 and imu["measurements"] == 2 * T_IMU.size - 2
    assert runs["fast"].n_measurements == odom["measurements"] + imu["measurements"]
    assert any("9 NaN/inf measurement elements left out; 2 measurements" in n for n in runs["fast"].notes)


def test_a_message_with_nothing_finite_is_as_if_absent(tmp_path, cfg):
    dirty = _log(
        tmp_path / "dirty",
        odom_edits={k: {70: NAN} for k in ("x", "y", "yaw", "vx", "vyaw")},
        imu_edits={"wz": {90: NAN}, "ax": {90: NAN}},
    )
    absent = _log(tmp_path / "absent", skip_odom={70}, skip_imu={90})
    for engine in ("fast", "filterpy"):
        with open_log(dirty) as log:
            a = run_ekf(log, cfg, engine=engine)
        with open_log(absent) as log:
            b = run_ekf(log, cfg, engine=engine)
        sa, sb = a.states(), b.states()
        for name in ("t_ns", "x", "y", "theta", "v", "omega"):
            np.testing.assert_allclose(getattr(sa, name), getattr(sb, name), rtol=0, atol=1e-9, err_msg=name)
        assert np.isfinite(sa.x).all()
        assert a.sensor_stats()["odom0"]["dropped"]["non_finite"] == 2
        assert a.sensor_stats()["imu0"]["dropped"]["non_finite"] == 2


def test_stamps_going_backwards_are_counted_and_said(tmp_path, cfg):
    """Every /odom stamp older than the one before (a clock running backwards): robot_localization
    keeps the first only; the count and a warning say so instead of a quiet "rejected 0"."""
    f = factory()
    odom = []
    for t in T_ODOM:
        stamp = T0 + round((10.0 - t) * 1e9)
        odom.append(
            (
                T0 + round(t * 1e9),
                f.odometry_2d(stamp, 0.0, 0.0, 0.0, 0.2, 0.0, pose_covariance=COV6, twist_covariance=COV6),
                "nav_msgs/msg/Odometry",
            )
        )
    path = write(tmp_path / "backwards", {"/odom": odom})
    body = "\n".join(["frequency: 20.0", "two_d_mode: true", "odom0: /odom", f"odom0_config: {config(['vx'])}"])
    c = load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    with open_log(path) as log:
        run = run_ekf(log, c)
    stats = run.sensor_stats()["odom0"]
    assert stats["dropped"]["out_of_order"] == T_ODOM.size - 1
    assert stats["measurements"] == 1
    warning = [n for n in run.notes if n.startswith("WARNING")]
    assert len(warning) == 1 and "/odom" in warning[0] and f"{T_ODOM.size - 1} of {T_ODOM.size}" in warning[0]


def test_ekf_cli_shows_the_drops_and_the_time_from_the_start(tmp_path):
    import json

    from tests.logs.test_bad_logs import cli

    dirty = _log(tmp_path / "dirty", **DIRTY)
    cfg_path = rl_yaml(tmp_path / "ekf.yaml", BODY)
    data = json.loads(cli("ekf", dirty, "--config", cfg_path, "--json").stdout)
    assert (
        data["sensors"]["odom0"]["non_finite_elements"] == 9 and data["sensors"]["imu0"]["dropped"]["non_finite"] == 2
    )
    assert data["final"]["t_from_start_s"] == pytest.approx(T_ODOM[-1], abs=0.05)
    text = cli("ekf", dirty, "--config", cfg_path).stdout
    assert f"final at {data['final']['t_from_start_s']:.3f} s from the log start" in text
    assert "odom0 (/odom): 9 NaN/inf measurement elements left out" in text and "dropped" in text


def _marked_log(path, gyro_var, accel_var, pose_x_var):
    """/imu: its first half's gyro covariance -1 (REP 145) when gyro_var is None; /odom: the x
    variance of every pose covariance ``pose_x_var``."""
    pose_cov = COV6.copy()
    pose_cov[0] = pose_x_var
    v = _truth()
    odom = odom_stream(T_ODOM, pose_cov=pose_cov, **v)
    half = T_IMU.size // 2
    accel = np.tile([0.02, 0.0, 9.80665], (T_IMU.size, 1))
    first = imu_stream(
        T_IMU[:half], wz=0.1, accel=accel[:half], gyro_var=-1.0 if gyro_var is None else gyro_var, accel_var=accel_var
    )
    second = imu_stream(T_IMU[half:], wz=0.1, accel=accel[half:], gyro_var=gyro_var or 1e-6, accel_var=accel_var)
    return write(
        path, {"/odom": odom, "/imu": first + second}, static_tf=[("base_link", "imu_link", (0.0, 0.0, 0.0), (0, 0, 0))]
    )


ABS = "treated as its absolute value (at least 1e-9) in the updates, as robot_localization's EKF does"
INITIAL = (
    "odom0 (/odom): the measurement that initialized the filter had a negative variance for x; P took the "
    "configured initial_estimate_covariance there (robot_localization copies it as it is)"
)


def test_covariance_markers_are_counted_and_said_alike_in_windows(tmp_path, cfg):
    """An IMU covariance[0] = -1 (REP 145) leaves that part out of those messages; a negative variance
    elsewhere is fused as its absolute value (as robot_localization does): both counted and said, in
    the whole-log and the windowed replay alike."""
    from ddr_replay.pipeline.estimating import run_ekf_windowed

    marked = _marked_log(tmp_path / "marked", None, -1e-4, -1e-4)
    with open_log(marked) as log:
        whole = run_ekf(log, cfg)
    with open_log(marked) as log:
        windowed = run_ekf_windowed(log, cfg, roles=log_roles(log), seconds=1.5)
    half, n_imu, n_odom = T_IMU.size // 2, T_IMU.size, T_ODOM.size
    expected = [
        f"imu0 (/imu): angular_velocity_covariance[0] = -1 (REP 145: not provided) on {half} of {n_imu} "
        "messages; that part of those messages is not fused",
        f"imu0 (/imu): negative variance on the diagonal of linear_acceleration_covariance on {n_imu} of "
        f"{n_imu} messages; " + ABS,
        f"odom0 (/odom): negative variance on the diagonal of pose covariance on {n_odom} of {n_odom} messages; " + ABS,
        INITIAL,
    ]
    for run in (whole, windowed):
        assert sorted(n for n in run.notes if "covariance" in n) == sorted(expected)
        stats = run.sensor_stats()
        assert stats["imu0"]["covariance"] == {
            "not_provided": {"angular_velocity": half},
            "negative_variance": {"linear_acceleration": n_imu},
        }
        assert stats["odom0"]["covariance"] == {
            "not_provided": {},
            "negative_variance": {"pose": n_odom},
            "initial_negative_variance": {"x": 1},
        }
        assert stats["imu0"]["parts"]["twist"]["measurements"] == n_imu - half
    assert windowed.notes == whole.notes
    assert windowed.sensor_stats()["imu0"]["covariance"] == whole.sensor_stats()["imu0"]["covariance"]

    # a negative variance updates as its absolute value: the same states as the positive one (the
    # pose's initializes the filter, where it takes initial_estimate_covariance: see the test below)
    for engine in ("fast", "filterpy"):
        states = []
        for name, accel_var in (("negative", -1e-4), ("positive", 1e-4)):
            with open_log(_marked_log(tmp_path / f"{name}_{engine}", None, accel_var, 1e-4)) as log:
                states.append(run_ekf(log, cfg, engine=engine))
        np.testing.assert_array_equal(states[0].result.x, states[1].result.x, err_msg=engine)
        np.testing.assert_array_equal(states[0].result.p_diag, states[1].result.p_diag, err_msg=engine)
        assert not any("negative" in n for n in states[1].notes)

    # the whole gyro not provided: "that part is not fused"
    none = _marked_log(tmp_path / "none", -1.0, 1e-4, 1e-4)
    with open_log(none) as log:
        run = run_ekf(log, cfg)
    assert (
        f"imu0 (/imu): angular_velocity_covariance[0] = -1 (REP 145: not provided) on {n_imu} of {n_imu} "
        "messages; that part is not fused"
    ) in run.notes


def test_a_negative_variance_never_initializes_p(tmp_path, cfg):
    """The first measurement initializes P from its covariance; a negative variance there takes the
    configured initial_estimate_covariance instead (P stays positive), alike in both engines."""
    p0 = float(np.asarray(cfg.initial_estimate_covariance, float)[0, 0])
    runs = {}
    for engine in ("fast", "filterpy"):
        with open_log(_marked_log(tmp_path / f"init_{engine}", 1e-6, 1e-4, -0.25)) as log:
            runs[engine] = run_ekf(log, cfg, engine=engine)
    for engine, run in runs.items():
        first = int(np.flatnonzero(run.result.status == STATUS_INITIALIZED)[0])
        event = int(np.flatnonzero((run.schedule.kind == EVENT_MEASUREMENT) & (run.schedule.index == first))[0])
        assert run.measurements.sensor[first] == 0 and run.measurements.mask[first, 0]  # /odom's x initializes
        assert run.result.p_diag[event, 0] == p0, engine  # not -0.25, and not its absolute value
        assert (run.result.p_diag[np.isfinite(run.result.p_diag[:, 0])] >= 0).all(), engine
        assert INITIAL in run.notes
        assert run.sensor_stats()["odom0"]["covariance"]["initial_negative_variance"] == {"x": 1}
    np.testing.assert_allclose(runs["fast"].result.x, runs["filterpy"].result.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(runs["fast"].result.p_diag, runs["filterpy"].result.p_diag, rtol=1e-9, atol=1e-15)


def test_an_all_zero_quaternion_is_identity_and_said(tmp_path):
    """preparePose takes an all-zero quaternion as identity and diagnoses it where orientation is
    fused: the replay does the same, and says on how many messages (the metrics leave such poses out
    instead: a zero quaternion is no rotation, geometry.yaw gives NaN)."""
    from ddr_replay import geometry

    odom = odom_stream(T_ODOM, x=0.2 * T_ODOM, yaw=0.3, vx=0.2)
    for _, msg, _ in odom[-20:]:
        q = msg.pose.pose.orientation
        q.x = q.y = q.z = q.w = 0.0
    log_path = write(tmp_path / "zq", {"/odom": odom})
    body = "\n".join(BODY.splitlines()[:4])  # frequency, two_d_mode, odom0 and its config
    cfg = load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    with open_log(log_path) as log:
        run = run_ekf(log, cfg)
        odom = log.read("/odom")
        assert np.isnan(odom.yaw_rad[-20:]).all() and np.isfinite(odom.yaw_rad[:-20]).all()
        first_zero = odom.t_ns[-20]
        from ddr_replay.pipeline.fusion import state_stream

        states, _ = state_stream(log, "/odom")  # the controller's state from the topic: those left out
        assert len(states) == T_ODOM.size - 20 and np.isfinite(states.theta).all()
    assert f"odom0 (/odom): all-zero orientation quaternion on 20 of {T_ODOM.size} messages" in " ".join(run.notes)
    # yaw 0.3 up to the first zero quaternion, then identity (yaw 0) fused: the estimate heads for 0
    s = run.states()
    assert abs(s.theta[s.t_ns < first_zero][-1] - 0.3) < 0.01 and abs(s.theta[-1]) < 0.1
    # the norm cancels in geometry.yaw; zero is NaN
    q = geometry.from_rpy(0.1, -0.2, 0.7)
    assert geometry.yaw(3.0 * q) == pytest.approx(0.7) and np.isnan(geometry.yaw(np.zeros(4)))
