"""The windowed replay (bounded memory on long logs) against the whole-log replay: the same states,
bit for bit, whatever the windows cut through: late stamps, out-of-order arrivals, a sensor that
starts late and one with a gap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ddr_replay.estimation.windowed import windowed_reason
from ddr_replay.logs import open_log
from ddr_replay.pipeline import log_roles
from ddr_replay.pipeline.estimating import run_ekf, run_ekf_windowed
from ddr_replay.scenario.presets import load_preset
from tests.estimation import synth

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"


def _same_run(path: Path, seconds: float) -> dict:
    cfg = load_preset("paper")
    with open_log(path) as log:
        roles = log_roles(log)
        whole = run_ekf(log, cfg, roles=roles)
    with open_log(path) as log:
        assert log.can_read_windows
        windowed = run_ekf_windowed(log, cfg, roles=roles, seconds=seconds)
    a, b = whole.states(), windowed.states()
    for name in ("t_ns", "x", "y", "theta", "v", "omega", "z"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert windowed.final() == whole.final()
    assert windowed.n_measurements == whole.n_measurements
    ta, la = whole.rejected()
    tb, lb = windowed.rejected()
    np.testing.assert_array_equal(tb, ta)
    assert lb == la
    ra, rb = whole.residuals(), windowed.residuals()
    assert ra.keys() == rb.keys()
    for label in ra:
        for x, y in zip(ra[label], rb[label], strict=True):
            np.testing.assert_array_equal(y, x, err_msg=label)
    np.testing.assert_array_equal(windowed.published_rows(), whole.published_rows())
    pa_, pb = whole.covariance_xy(), windowed.covariance_xy()
    for x, y in zip(pa_, pb, strict=True):
        np.testing.assert_array_equal(y, x)
    # the statistics are sums over batches: equal up to the order of the additions
    sa, sb = whole.sensor_stats(), windowed.sensor_stats()
    assert json.dumps(sa, sort_keys=True, default=str).count(":") == json.dumps(sb, sort_keys=True, default=str).count(
        ":"
    )
    for sensor, entry in sa.items():
        for key in ("measurements", "used", "rejected", "empty", "dropped", "non_finite_elements"):
            assert sb[sensor][key] == entry[key]
        for part, stats in entry["parts"].items():
            other = sb[sensor]["parts"][part]
            assert other.keys() == stats.keys()
            for k, v in stats["innovation_rms"].items():
                assert other["innovation_rms"][k] == pytest.approx(v, rel=1e-12, abs=1e-15)
            assert other["nis_mean"] == pytest.approx(stats["nis_mean"], rel=1e-12)
    assert windowed.notes == whole.notes
    return sb


@pytest.mark.parametrize(
    "name", ["create3_intelligent_vo_failure", "create3_intelligent_smooth", "create3_fbl_soft.mcap"]
)
def test_sample_logs_fuse_the_same_in_windows(name):
    """MCAP and sqlite3 storage; 7-second windows cut every sensor's stream many times."""
    _same_run(SAMPLES / name, 7.0)


def test_late_stamps_out_of_order_arrivals_and_gaps(tmp_path):
    t = np.arange(0.0, 12.0, 0.05)
    odom = synth.odom_stream(t, vx=0.2, vyaw=0.1, x=0.2 * t, yaw=0.1 * t)
    imu = synth.imu_stream(np.arange(0.0, 12.0, 0.01), wz=0.1, latency_ns=450_000_000)  # arrives 0.45 s late
    f = synth.factory()
    # a pose topic that starts at 3 s, stops between 6 and 8 s, and delivers two messages out of order
    # (stamped older than one that came before them: dropped, as robot_localization's callbacks do)
    times = [s for s in np.arange(3.0, 12.0, 0.1) if not 6.0 <= s < 8.0]
    vo = []
    for s in times:
        stamp = synth.T0 + round(s * 1e9)
        vo.append(
            (
                stamp + 30_000_000,
                f.odometry_2d(
                    stamp,
                    0.2 * s,
                    0.0,
                    0.1 * s,
                    0.0,
                    0.0,
                    frame_id="odom",
                    child_frame_id="base_link",
                    pose_covariance=synth.COV6,
                    twist_covariance=synth.COV6 * 1e6,
                ),
                "nav_msgs/msg/Odometry",
            )
        )
    late = [(vo[k][0] + 450_000_000, vo[k - 3][1], "nav_msgs/msg/Odometry") for k in (10, 40)]
    log = synth.write(
        tmp_path / "late.mcap",
        {"/odom": odom, "/imu": imu, "/visual_odom": vo + late},
        static_tf=[("base_link", "imu_link", (0, 0, 0), (0, 0, 0))],
    )
    stats = _same_run(log, 1.0)
    assert [s["dropped"]["out_of_order"] for s in stats.values() if s["topic"] == "/visual_odom"] == [2]


def test_what_needs_the_whole_log():
    cfg = load_preset("paper")
    assert windowed_reason(cfg) is None
    import dataclasses

    assert "timer" in windowed_reason(dataclasses.replace(cfg, emulate_timer=True))
    assert "faults" in windowed_reason(cfg, faults=["vo:drop:1-2"])


def test_windows_hold_every_message_once():
    for name in ("create3_intelligent_vo_failure", "create3_intelligent_smooth"):
        with open_log(SAMPLES / name) as log:
            topics = ["/odom", "/imu", "/visual_odom", "/cmd_vel"]
            parts = list(log.windows(topics, seconds=8.0))
            whole = {t: log.read(t) for t in topics}
        assert len(parts) > 5
        for topic in topics:
            cat = type(whole[topic]).concat([w[topic] for w in parts if len(w[topic])])
            assert len(cat) == len(whole[topic])
            order = np.argsort(cat.log_ns, kind="stable")  # windows are in log time; within one, header order
            np.testing.assert_array_equal(np.sort(cat.log_ns), np.sort(whole[topic].log_ns))
            assert np.all(np.diff(cat.log_ns[order]) >= 0)
            np.testing.assert_array_equal(cat.t_ns, whole[topic].t_ns)  # these topics arrive in stamp order


def test_topics_on_another_clock_go_to_the_whole_log(tmp_path):
    """An IMU stamped 2.5 s off log time is another clock: the whole-log read moves it onto the others'
    through its log times; the windowed replay cannot know that median in advance and says so."""
    from ddr_replay.estimation.windowed import WholeLogNeeded
    from ddr_replay.pipeline.running import RunConfig, replay

    t = np.arange(0.0, 12.0, 0.05)
    log = synth.write(
        tmp_path / "clocks.mcap",
        {
            "/odom": synth.odom_stream(t, vx=0.2, x=0.2 * t),
            "/imu": synth.imu_stream(np.arange(0.0, 12.0, 0.01), wz=0.1, latency_ns=2_500_000_000),
        },
        static_tf=[("base_link", "imu_link", (0, 0, 0), (0, 0, 0))],
    )
    cfg = load_preset("paper")
    with open_log(log) as opened, pytest.raises(WholeLogNeeded):
        run_ekf_windowed(opened, cfg, roles=log_roles(opened), seconds=1.0)
    with open_log(log) as opened:
        r = replay(opened, RunConfig(ekf_preset="paper"))
        whole = run_ekf(opened, cfg, roles=log_roles(opened))
    assert not r.windowed
    np.testing.assert_array_equal(r.ekf_run.states().x, whole.states().x)


def test_sqlite_without_a_timestamp_index_is_read_whole(tmp_path):
    """Range reads on a table without the index would scan it once per window: the run reads whole."""
    import shutil
    import sqlite3

    from ddr_replay.pipeline.running import RunConfig, replay

    copy = tmp_path / "bag"
    shutil.copytree(SAMPLES / "create3_intelligent_smooth", copy)
    (db,) = copy.glob("*.db3")
    with sqlite3.connect(db) as con:
        names = [r[1] for r in con.execute("PRAGMA index_list(messages)")]
        assert names, "rosbag2 bags index the timestamp"
        for name in names:
            con.execute(f'DROP INDEX "{name}"')
    with open_log(copy) as log:
        assert not log.can_read_windows
        plain = replay(log, RunConfig())
    with open_log(SAMPLES / "create3_intelligent_smooth") as log:
        indexed = replay(log, RunConfig())
    assert indexed.windowed and not plain.windowed
    np.testing.assert_array_equal(plain.ekf_run.states().x, indexed.ekf_run.states().x)
    np.testing.assert_array_equal(plain.control.trace.cmd, indexed.control.trace.cmd)
    assert plain.metrics["E_theta"] == indexed.metrics["E_theta"]
    assert plain.metrics["estimation"] == indexed.metrics["estimation"]


def test_a_windowed_run_reproduces_the_simulated_commands_exactly():
    """The sample log's /cmd_vel came from the closed loop on the streaming EKF; the windowed run's
    fused states and the open-loop re-simulation over them give back the very same commands."""
    from ddr_replay.pipeline.running import RunConfig, replay

    with open_log(SAMPLES / "create3_intelligent_vo_failure") as log:
        r = replay(log, RunConfig())
    assert r.windowed
    err = r.control.summary["cmd_error"]
    assert err["compared"] == len(r.control.trace) > 1000
    assert err["v_max"] == 0.0 and err["omega_max"] == 0.0


def test_a_log_damaged_half_way_fails_the_run_without_a_partial_table(tmp_path):
    import shutil

    from ddr_replay.errors import DdrReplayError
    from ddr_replay.pipeline.running import run_one

    copy = tmp_path / "log"
    shutil.copytree(SAMPLES / "create3_intelligent_vo_failure", copy)
    (mcap,) = copy.glob("*.mcap")
    with open_log(copy) as log:
        chunks = list(log._storages[0]._reader.chunks)
    assert len(chunks) >= 5
    middle = chunks[len(chunks) // 2]
    data = bytearray(mcap.read_bytes())
    at = middle.chunk_start_offset + 9 + 60  # inside the chunk's compressed records
    data[at : at + 64] = bytes(64)
    mcap.write_bytes(bytes(data))
    out = tmp_path / "run"
    with pytest.raises(DdrReplayError) as err:
        run_one(copy, out)
    assert mcap.name in str(err.value) or str(copy) in str(err.value)
    assert not (out / "fused.parquet").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left either
