"""`ddr-replay sync` and `--time-offset`: delays the simulator injects are recovered, a straight run
says "not observable", pose-only sources, a topic on another clock, and the sign end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay.estimation import delays
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.pipeline.syncing import sync
from ddr_replay.simulation import SimulationConfig, simulate

runner = CliRunner()
IMU_DELAY, LIDAR_DELAY = 0.03, 0.05


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def delayed(tmp_path_factory):
    """40 s of the figure eight with the IMU 30 ms and the lidar odometry 50 ms late."""
    path = tmp_path_factory.mktemp("sync") / "delayed"
    simulate(
        SimulationConfig(
            duration_s=40.0, seed=21, trajectory="figure8", delays=(("/imu", IMU_DELAY), ("/odom_rf2o", LIDAR_DELAY))
        ),
        path,
    )
    return path


def rows(result: dict) -> dict:
    return {r["topic"]: r for r in result["topics"]}


def test_known_delays_recovered(delayed):
    r = rows(sync(delayed))
    assert r["/odom"]["reference"] and r["/odom"]["method"] == "poses (differentiated)"  # not its aliased twist
    imu, lidar, vo = r["/imu"], r["/odom_rf2o"], r["/visual_odom"]
    assert imu["observable"] and imu["method"] == "gyro"
    assert abs(imu["offset_s"] - IMU_DELAY) < 0.002  # 40 s here; the benchmark measures the 90 s sample log
    assert lidar["observable"] and abs(lidar["offset_s"] - LIDAR_DELAY) < 0.004
    assert abs(vo["offset_s"]) < max(0.004, 3 * vo["std_s"])  # not delayed
    for row in (imu, lidar):
        assert 0 < row["std_s"] < 0.005 and row["correlation"] >= delays.MIN_CORRELATION
    # a late-stamping driver: the receive latency is what it was (log time follows the late stamp)
    assert imu["latency_s"]["median"] == pytest.approx(0.001, abs=1e-4) and imu["clock"] == "log"


def test_pose_only_sources(delayed):
    """/odom_rf2o is an Odometry with an all-zero twist; a TF chain is poses too."""
    r = rows(sync(delayed, topics=["/odom_rf2o", "/tf:odom.base_link"]))
    assert r["/odom_rf2o"]["method"] == "poses (differentiated)"
    tf = r["/tf:odom.base_link"]
    assert tf["method"] == "poses (differentiated)" and tf["observable"]
    assert abs(tf["offset_s"]) < 0.003  # /tf is published from /odom's own poses


def test_topics_repeated_or_comma_separated(delayed):
    import json

    one = cli("sync", delayed, "--topics", "/imu,/odom_rf2o", "--json")
    two = cli("sync", delayed, "--topics", "/imu", "--topics", "/odom_rf2o", "--json")
    assert one.exit_code == 0 and two.exit_code == 0, one.output + two.output
    assert json.loads(one.stdout) == json.loads(two.stdout)
    assert {r["topic"] for r in json.loads(one.stdout)["topics"]} == {"/odom", "/imu", "/odom_rf2o"}


def test_scenario_records_delays(delayed):
    with open_log(delayed) as log:
        assert log.scenario["delays"] == {"/imu": IMU_DELAY, "/odom_rf2o": LIDAR_DELAY}
        assert log.scenario["trajectory"] == "figure8"


def test_sign_end_to_end(delayed):
    """sync, then --time-offset with what it printed: the offsets are gone and the APE improves."""
    out = cli("sync", delayed, "--json")
    assert out.exit_code == 0, out.output
    found = {
        r["topic"]: r["offset_s"]
        for r in json.loads(out.output)["topics"]
        if r["observable"] and not r.get("reference")
    }
    flags = [a for t in ("/imu", "/odom_rf2o") for a in ("--time-offset", f"{t}={found[t]}")]
    again = cli("sync", delayed, "--json", *flags)
    r = rows(json.loads(again.output))
    assert abs(r["/imu"]["offset_s"]) < 0.001 and abs(r["/odom_rf2o"]["offset_s"]) < 0.001

    def ape(*extra):
        out = cli("ape", delayed, "/ground_truth", "/odom_rf2o", "--association", "interpolate", "--json", *extra)
        return json.loads(out.output)["rmse"]

    assert ape("--time-offset", f"/odom_rf2o={found['/odom_rf2o']}") < ape()
    # and the wrong sign makes it worse
    assert ape("--time-offset", f"/odom_rf2o={-found['/odom_rf2o']}") > ape()


def test_time_offset_moves_every_time(delayed):
    with open_log(delayed) as a, open_log(delayed, ReadOptions(time_offsets=(("/imu", 0.03), ("/tf", 0.01)))) as b:
        x, y = a.read("/imu"), b.read("/imu")
        assert np.array_equal(x.header_ns - y.header_ns, np.full(len(x), 30_000_000))
        assert np.array_equal(x.log_ns - y.log_ns, np.full(len(x), 30_000_000))
        assert np.array_equal(a.read("/odom").t_ns, b.read("/odom").t_ns)  # other topics untouched
        assert np.all(a.read("/tf").t_ns - b.read("/tf").t_ns == 10_000_000)


def test_bad_time_offsets(delayed):
    out = cli("sync", delayed, "--time-offset", "/nope=0.1")
    assert out.exit_code == 2 and "/nope" in out.output
    for bad in ("/imu=nan", "/imu=inf", "/imu=20", "/imu", "=0.1"):
        out = cli("ape", delayed, "/ground_truth", "/odom", "--time-offset", bad)
        assert out.exit_code == 2 and "--time-offset" in out.output, (bad, out.output)


def test_straight_line_is_not_observable(tmp_path):
    """A straight run: no rotation to correlate, so no number (never a confident wrong one)."""
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    rng = np.random.default_rng(3)
    t0 = 1_700_000_000_000_000_000
    with LogWriter(tmp_path / "straight", storage="mcap") as w:
        f = MessageFactory(w.ts)
        for i in range(60 * 20):
            t = t0 + i * 50_000_000
            w.write("/odom", t + 2_000_000, f.odometry_2d(t, 0.2 * i * 0.05, 0.0, 0.0, 0.2, rng.normal(0, 0.01)))
            for j in range(5):
                ti = t + j * 10_000_000
                w.write("/imu", ti + 1_000_000, f.imu(ti, angular_velocity=(0.0, 0.0, 0.002 + rng.normal(0, 0.003))))
    r = rows(sync(tmp_path / "straight"))["/imu"]
    assert not r["observable"] and r["offset_s"] is None and r["std_s"] is None
    assert "too little rotation" in r["reason"]
    out = cli("sync", tmp_path / "straight")
    assert out.exit_code == 0 and "not observable" in out.output


def test_topic_on_another_clock(delayed, tmp_path):
    """An IMU stamped on a boot clock (1000 s off): it is compared through its log times and says so;
    the offset found there, applied, aligns it too."""
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import copy_with_topics, writer_typestore

    f = MessageFactory(writer_typestore())
    with open_log(delayed) as log:
        imu = log.read("/imu")
        boot = [
            (int(lt), f.imu(int(h) - 1000 * 10**9, angular_velocity=tuple(w)))
            for lt, h, w in zip(imu.log_ns, imu.header_ns, imu.angular_velocity, strict=True)
        ]
        copy_with_topics(log, tmp_path / "boot", {"/imu_boot": ("sensor_msgs/msg/Imu", boot)})
    r = rows(sync(tmp_path / "boot", topics=["/imu_boot"]))["/imu_boot"]
    assert r["clock"].startswith("other") and r["latency_s"]["median"] == pytest.approx(1000.001, abs=1e-3)
    # through log times: its 30 ms, its 1 ms latency, less the 2 ms the reference's clock is behind log time
    assert r["observable"] and abs(r["offset_s"] - (IMU_DELAY + 0.001 - 0.002)) < 0.003
    again = rows(
        sync(tmp_path / "boot", topics=["/imu_boot"], options=ReadOptions(time_offsets=(("/imu_boot", r["offset_s"]),)))
    )["/imu_boot"]
    assert abs(again["offset_s"]) < 0.001


def test_run_sync_report(delayed, tmp_path):
    out = cli("run", delayed, "--sync", "--no-recording", "--no-figures", "-o", tmp_path / "run")
    assert out.exit_code == 0, out.output
    report = (tmp_path / "run" / "report.md").read_text()
    assert "## Sensor time offsets" in report and "`/imu` | gyro | +" in report
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert abs(cfg["run"]["time_offsets"]["/imu"] - IMU_DELAY) < 0.002


def test_estimator_on_arrays():
    """The pure function: a shifted copy is found to a fraction of the grid; pure noise is not."""
    t = np.arange(0, 60, 0.05)
    w = 0.4 * np.sin(2 * np.pi * t / 12) + 0.1 * np.sin(2 * np.pi * t / 3.1)
    ref = delays.rate_signal(t, w, "twist")
    est = delays.estimate_offset(ref, delays.rate_signal(t + 0.0123, w, "twist"))
    assert est.observable and est.offset_s == pytest.approx(0.0123, abs=2e-4)
    rng = np.random.default_rng(0)
    noise = delays.estimate_offset(
        delays.rate_signal(t, rng.normal(0, 0.1, t.size), "x"), delays.rate_signal(t, rng.normal(0, 0.1, t.size), "x")
    )
    assert not noise.observable and noise.offset_s is None


@pytest.mark.parametrize("n, extra", [(1000, 0), (997, 40), (4099, 501), (12, 3)])
def test_cross_correlation_is_the_direct_sum(n, extra):
    # out[L] = sum_i r[i] s[i + L]: the FFT's circular correlation must equal the plain sum at every lag
    rng = np.random.default_rng(n)
    r, s = rng.normal(size=n), rng.normal(size=n + extra)
    direct = np.array([r @ s[lag : lag + n] for lag in range(extra + 1)])
    np.testing.assert_allclose(delays._xcorr(r, s), direct, rtol=0, atol=1e-9 * n)


def test_run_sync_threshold_is_student_t_for_the_jackknife():
    """An offset is applied at the two-sided 99.73 % (a normal's 3 sigma) of Student's t with the
    jackknife's BLOCKS - 1 degrees of freedom."""
    from scipy.stats import norm, t

    from ddr_replay.pipeline.syncing import SIGNIFICANT

    assert delays.BLOCKS == 10
    quantile = t.ppf(1 - norm.sf(3), delays.BLOCKS - 1)  # 4.094
    assert abs(SIGNIFICANT - quantile) < 0.005


def test_run_sync_leaves_the_undelayed_visual_odometry_alone(tmp_path):
    """The delayed sample log (its scenario: IMU 30 ms, lidar odometry 50 ms, visual odometry on time):
    the two delays are applied; the visual odometry's estimate (about 3 standard errors, what a 10-block
    jackknife gives by chance in 1.5 % of logs) is not."""
    from ddr_replay.pipeline.syncing import observable_offsets

    sample = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_figure8_delayed"
    with open_log(sample) as log:
        assert log.scenario["delays"] == {"/imu": IMU_DELAY, "/odom_rf2o": LIDAR_DELAY}
    applied = dict(observable_offsets(sync(sample), skip=("/ground_truth",)))
    assert set(applied) == {"/imu", "/odom_rf2o"}
    assert abs(applied["/imu"] - IMU_DELAY) < 0.001 and abs(applied["/odom_rf2o"] - LIDAR_DELAY) < 0.003


def test_run_sync_reports_what_it_did_to_the_fused_ape(tmp_path):
    """The issue: the delayed sample log's report shows what `run --sync` does to the fused APE. The
    APE without sync's offsets is the plain run's, the one with them the run's own."""
    from ddr_replay import pipeline

    sample = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_figure8_delayed"
    plain = pipeline.run_one(sample, tmp_path / "plain", pipeline.RunConfig(recording=False, figures=False))
    synced = pipeline.run_one(sample, tmp_path / "sync", pipeline.RunConfig(recording=False, figures=False, sync=True))
    fused = lambda s: s["metrics"]["estimation"]["sources"]["fused"]["ape_translation_rmse"]  # noqa: E731
    assert synced["sync"]["fused_ape"] == {"with_sync": fused(synced), "without_sync": fused(plain)}
    assert fused(synced) != fused(plain)
    report = (tmp_path / "sync" / "report.md").read_text()
    assert f"{fused(synced):.4f} m with sync's offsets, {fused(plain):.4f} m without them" in report
    # and what it recovers next to what the simulator injected (the scenario's delays)
    imu = next(line for line in report.splitlines() if line.startswith("| `/imu` | gyro"))
    assert imu.endswith("| yes | log | +30.00 |") and "| +29.9" in imu
