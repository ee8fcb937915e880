"""ddr-replay run: the whole way, on the sample logs and on plain recordings without a scenario."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.main import app, global_flags_first
from tests.helpers import tree_digest

runner = CliRunner()
RUGGED_IC = "sample_logs/create3_intelligent_rugged"
RUGGED_FBL = "sample_logs/create3_fbl_rugged"


def run(*args):
    return runner.invoke(app, global_flags_first([str(a) for a in args]))


@pytest.fixture(scope="module")
def rugged_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "ic"
    result = run("run", RUGGED_IC, "-o", out, "-q")
    assert result.exit_code == 0, result.stderr
    return out


def test_run_writes_every_output(rugged_run):
    names = {p.name for p in rugged_run.iterdir()}
    assert names >= {
        "report.md",
        "metrics.json",
        "fused.parquet",
        "control.parquet",
        "replay.rrd",
        "config.json",
        "trajectory.png",
        "velocity_errors.png",
    }
    assert not [n for n in names if n.startswith(".")], "no temporary files left behind"
    metrics = json.loads((rugged_run / "metrics.json").read_text())
    for key in ("E_x", "E_y", "E_theta", "E_v", "E_omega"):
        assert isinstance(metrics[key], float) and 0 < metrics[key] < 0.2
    # The sample log carries motion-capture ground truth: every source is compared with it.
    est = metrics["estimation"]
    assert est["ground_truth"] == "/ground_truth"
    assert set(est["sources"]) == {"wheel_odom", "lidar_odom", "visual_odom", "fused"}
    # The simulator ran the same controller on the same fused state: the logged commands come back.
    control = pd.read_parquet(rugged_run / "control.parquet")
    assert len(control) == 1501
    assert (control["cmd_v"] - control["logged_v"]).abs().max() < 1e-9
    assert len(pd.read_parquet(rugged_run / "fused.parquet")) > 10000
    assert metrics["skipped"] == []


def test_report_says_what_was_replayed(rugged_run):
    report = (rugged_run / "report.md").read_text()
    for heading in (
        "## State estimation (EKF replay)",
        "## Controller re-simulation",
        "## Tracking metrics",
        "## Estimation errors against `/ground_truth`",
        "## Files",
    ):
        assert heading in report
    assert "intelligent controller (eta 0.8), rugged floor" in report
    assert "v RMSE 0.000000 m/s" in report  # the command reconstruction error
    metrics = json.loads((rugged_run / "metrics.json").read_text())
    assert f"| E_theta | {metrics['E_theta']:.4f} |" in report
    assert "## Skipped" not in report


def test_config_json_repeats_the_run(rugged_run, tmp_path):
    config = json.loads((rugged_run / "config.json").read_text())
    assert config["controller"]["eta_v"] == 0.8 and config["controller"]["reference"]["kind"] == "circle"
    assert {s.get("topic") for s in config["ekf"]["sensor"]} == {"/odom", "/imu", "/odom_rf2o", "/visual_odom"}
    again = tmp_path / "again"
    result = run(
        "run", RUGGED_IC, "--config", rugged_run / "config.json", "-o", again, "-q", "--no-recording", "--no-figures"
    )
    assert result.exit_code == 0, result.stderr
    first, second = (json.loads((d / "metrics.json").read_text()) for d in (rugged_run, again))
    for key in ("E_x", "E_y", "E_theta", "E_v", "E_omega"):
        assert second[key] == first[key]
    assert second["estimation"] == first["estimation"]
    assert not (again / "replay.rrd").exists()


def test_run_config_overrides_the_learning_rate(rugged_run, tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text("[run]\nrecording = false\nfigures = false\n\n[controller]\neta = 0.2\n")
    result = run("run", RUGGED_IC, "--config", cfg, "-o", tmp_path / "slow", "-q")
    assert result.exit_code == 0, result.stderr
    config = json.loads((tmp_path / "slow" / "config.json").read_text())
    assert config["controller"]["eta_v"] == 0.2
    # Another learning rate commands something else than what the robot was sent.
    control = pd.read_parquet(tmp_path / "slow" / "control.parquet")
    assert (control["cmd_v"] - control["logged_v"]).abs().max() > 1e-4


def test_command_line_ekf_replaces_the_configurations(rugged_run, tmp_path):
    # config.json carries the run's EKF as an [ekf] table; --ekf-preset on the command line must win
    # over it, as README's order says (it was silently ignored).
    config = json.loads((rugged_run / "config.json").read_text())
    config["ekf"]["process_noise"] = [10 * q for q in config["ekf"]["process_noise"]]
    changed = tmp_path / "changed.json"
    changed.write_text(json.dumps(config))
    quiet = ("-q", "--no-recording", "--no-figures")
    assert run("run", RUGGED_IC, "--config", changed, "-o", tmp_path / "table", *quiet).exit_code == 0
    result = run("run", RUGGED_IC, "--config", changed, "--ekf-preset", "paper", "-o", tmp_path / "preset", *quiet)
    assert result.exit_code == 0, result.stderr

    def fused_ape(out):
        return json.loads((out / "metrics.json").read_text())["estimation"]["sources"]["fused"]["ape_translation_rmse"]

    # the sample log's scenario names the paper preset: the plain run used it
    assert fused_ape(tmp_path / "preset") == fused_ape(rugged_run)
    assert fused_ape(tmp_path / "table") != fused_ape(rugged_run)
    assert "[ekf]" not in (tmp_path / "preset" / "report.md").read_text()


def test_existing_output_needs_force(rugged_run):
    before = tree_digest(rugged_run)
    result = run("run", RUGGED_IC, "-o", rugged_run, "--no-recording", "--no-figures")
    assert result.exit_code == 2
    assert "not empty" in result.stderr and "--force" in result.stderr and "Traceback" not in result.output
    assert tree_digest(rugged_run) == before


def test_bad_run_config_is_one_line(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text("[run]\nekf_presett = 'paper'\n")
    result = run("run", RUGGED_IC, "--config", cfg, "-o", tmp_path / "out")
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and str(cfg) in line and "did you mean ekf_preset" in line


def test_several_logs_in_parallel_with_a_summary(tmp_path):
    root = tmp_path / "runs"
    result = run("run", RUGGED_IC, RUGGED_FBL, "-o", root, "--workers", "2", "--no-recording", "--no-figures", "-q")
    assert result.exit_code == 0, result.stderr
    summary = json.loads((root / "summary.json").read_text())
    assert summary["workers"] == 2
    rows = {r["controller"]: r for r in summary["runs"]}
    assert set(rows) == {"intelligent", "fbl"} and not any(r["error"] for r in rows.values())
    # The paper's claim on the rugged floor: the adaptive controller tracks better (README's Table I).
    for row in ("E_x", "E_y", "E_theta", "E_v", "E_omega"):
        assert rows["intelligent"][row] < rows["fbl"][row], row
    table = (root / "summary.md").read_text()
    assert "create3_intelligent_rugged/report.md" in table and "create3_fbl_rugged/report.md" in table
    for name in ("create3_intelligent_rugged", "create3_fbl_rugged"):
        assert (root / name / "report.md").is_file()


def test_several_logs_one_after_the_other_in_this_process(tmp_path):
    """--workers 1 (also the default on a one-core machine) runs the logs in this process: the end of
    the command's output block raised ValueError (list.remove) with a traceback. Same outputs as in
    parallel processes."""
    parallel = run("run", RUGGED_IC, RUGGED_FBL, "-o", tmp_path / "p", "--workers", "2", "--no-recording", "-q")
    serial = run("run", RUGGED_IC, RUGGED_FBL, "-o", tmp_path / "s", "--workers", "1", "--no-recording", "-q")
    assert serial.exit_code == 0 and parallel.exit_code == 0, serial.stderr + parallel.stderr
    rows = [json.loads((tmp_path / d / "summary.json").read_text())["runs"] for d in ("p", "s")]
    fields = ("E_x", "E_y", "E_theta", "E_v", "E_omega", "fused_ape")
    assert [[r[f] for f in fields] for r in rows[0]] == [[r[f] for f in fields] for r in rows[1]]


def test_a_damaged_log_among_several_leaves_no_folder_of_its_name(tmp_path):
    from pathlib import Path

    broken = tmp_path / "broken.mcap"
    broken.write_bytes(Path("sample_logs/create3_fbl_soft.mcap").read_bytes()[:5000])  # cut in its first chunk
    root = tmp_path / "runs"
    result = run("run", RUGGED_FBL, broken, "-o", root, "--workers", "1", "--no-recording", "--no-figures", "-q")
    assert result.exit_code == 2 and "broken.mcap" in result.stderr
    assert (root / "create3_fbl_rugged" / "report.md").is_file()  # the other log finished
    assert not (root / "broken").exists()  # it was left as an empty folder
    [failed] = [r for r in json.loads((root / "summary.json").read_text())["runs"] if r["error"]]
    assert "damaged or truncated" in failed["error"]


def test_plain_recording_does_what_it_allows(shared_data, tmp_path):
    """A real Neato recording (/odom, /cmd_vel, /scan, /tf), no scenario: EKF, recording, and a report
    that names what it skipped and the options that would enable it; exit 0."""
    out = tmp_path / "square"
    result = run("run", shared_data / "comprobo24" / "drive_square", "-o", out)
    assert result.exit_code == 0, result.stderr
    report = (out / "report.md").read_text()
    assert "## Skipped" in report and "--reference circle:cx,cy,r,omega" in report and "--truth TOPIC" in report
    assert "| wheel | `/odom` | 194 | 0 |" in report  # the log's 194 odometry messages, all fused
    assert (out / "fused.parquet").is_file() and (out / "replay.rrd").is_file()
    assert not (out / "control.parquet").exists()
    assert "skipped: controller re-simulation" in result.stderr
    wrote = next(ln for ln in result.stderr.splitlines() if ln.startswith("wrote "))
    assert wrote.count("report.md") == 1 and all(p.name in wrote for p in out.iterdir())  # each file once
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics["skipped"]) == 2 and "E_x" not in metrics


def test_plain_recording_with_a_truth_topic_and_a_reference(shared_data, tmp_path):
    out = tmp_path / "square"
    result = run(
        "run",
        shared_data / "comprobo24" / "drive_square",
        "-o",
        out,
        "--truth",
        "/odom",
        "--reference",
        "circle:0.382,0.420,0.594,0.176",
        "--no-recording",
        "--no-figures",
        "-q",
        "--no-scan-odom",
    )  # /odom alone: no lidar odometry derived from /scan
    assert result.exit_code == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["estimation"]["ground_truth"] == "/odom"
    fused = metrics["estimation"]["sources"]["fused"]
    # Velocities fused from /odom itself: the fused twist follows the odometry's closely.
    assert fused["v"]["rmse"] < 0.01
    assert isinstance(metrics["E_theta"], float) and metrics["skipped"] == []
    assert (out / "control.parquet").is_file()


def test_plain_recording_of_a_square_refuses_a_fitted_circle(shared_data, tmp_path):
    """The square is no circle: ``--reference fit`` is refused with the fit's numbers, exit 2."""
    result = run(
        "run",
        shared_data / "comprobo24" / "drive_square",
        "-o",
        tmp_path / "square",
        "--reference",
        "fit",
        "--no-recording",
        "--no-figures",
        "-q",
    )
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert (
        "\n" not in line
        and "is not a circle" in line
        and "RMS radial residual" in line
        and "Traceback" not in result.output
    )


@pytest.mark.parametrize(
    "command, option, name, text, message",
    [
        ("run", "--config", "run.toml", "[run\n", "not valid TOML"),
        ("run", "--config", "run.yaml", "run: [1, 2\n", "not valid YAML"),
        ("run", "--ekf-config", "ekf.yaml", "ekf: {sensor: [\n", "not valid YAML"),
        ("control", "--config", "c.toml", "[controller\n", "not valid TOML"),
        ("control", "--config", "c.yaml", "controller: {eta: [\n", "not valid YAML"),
    ],
)
def test_malformed_config_files_are_one_line(tmp_path, command, option, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    result = run(command, RUGGED_IC, option, path, "-o", tmp_path / "out")
    assert result.exit_code == 2, result.output
    line = result.stderr.strip()
    assert "\n" not in line and str(path) in line and message in line and "Traceback" not in result.output


def test_static_tf_lets_run_fuse_a_log_without_its_mounting(tmp_path, shared_data):
    """The abitobot bag (Gazebo, Jazzy) has an IMU in frame abitobot/base_footprint/imu_sensor and no
    /tf: run skipped the EKF and told the user to give a transform it had no option for. With
    --static-tf it fuses all 4712 IMU messages, and the fused yaw is the gyro's integral (numpy);
    config.json repeats the run."""
    import numpy as np

    from ddr_replay.logs import open_log

    bag = shared_data / "abitobot" / "rosbag"
    without = run("run", bag, "-o", tmp_path / "a", "--no-recording", "--no-figures")
    assert without.exit_code == 0, without.stderr
    assert '--static-tf "base_link abitobot/base_footprint/imu_sensor X Y Z ROLL PITCH YAW"' in without.stderr
    tf = "base_link abitobot/base_footprint/imu_sensor 0 0 0 0 0 0"
    given = run("run", bag, "-o", tmp_path / "b", "--no-recording", "--no-figures", "--static-tf", tf)
    assert given.exit_code == 0, given.stderr
    fused = pd.read_parquet(tmp_path / "b" / "fused.parquet")
    with open_log(bag) as log:
        imu = log.read("/imu/data")
    assert len(fused) == len(imu.t_ns) == 4712
    gyro = np.trapezoid(imu.angular_velocity[:, 2], imu.t_ns / 1e9)
    assert fused["yaw"].iloc[-1] == pytest.approx(gyro, abs=1e-4)
    config = json.loads((tmp_path / "b" / "config.json").read_text())
    assert config["run"]["static_tfs"] == [tf]
    again = run(
        "run", bag, "-o", tmp_path / "c", "--no-recording", "--no-figures", "--config", tmp_path / "b" / "config.json"
    )
    assert again.exit_code == 0, again.stderr
    assert pd.read_parquet(tmp_path / "c" / "fused.parquet").equals(fused)


@pytest.mark.parametrize(
    "value, words",
    [("5", "run.static_tfs: a list"), ('["base_link imu 0 0 0"]', "run.static_tfs 'base_link imu 0 0 0': write")],
)
def test_bad_static_tfs_in_a_run_configuration(tmp_path, value, words):
    cfg = tmp_path / "run.toml"
    cfg.write_text(f"[run]\nstatic_tfs = {value}\n")
    result = run("run", RUGGED_IC, "-o", tmp_path / "o", "--config", cfg)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "run.toml" in lines[0], result.stderr


@pytest.fixture(scope="module")
def scans_only(tmp_path_factory):
    """create3_intelligent_smooth without its lidar odometry topic: /scan is the lidar's only record."""
    from pathlib import Path

    from tests.helpers import copy_without

    src = Path("sample_logs/create3_intelligent_smooth")
    return copy_without(src, tmp_path_factory.mktemp("scans") / "scans_only", {"/odom_rf2o"})


def test_every_command_fuses_what_run_fuses(scans_only, tmp_path):
    """run derives the lidar odometry from /scan; metrics, control, view and ape's EKF source fused the
    log without it and printed other numbers for the same log (Table I's E_x 0.0520 against run's
    0.0512, fused APE 0.0269 against 0.0252). Now each fuses what run fuses and says so, and
    --no-scan-odom turns it off in each."""
    r = run("run", scans_only, "-o", tmp_path / "r", "--no-recording", "--no-figures", "-q")
    assert r.exit_code == 0, r.stderr
    ran = json.loads((tmp_path / "r" / "metrics.json").read_text())
    m = run("metrics", scans_only, "--json", "-q")
    assert m.exit_code == 0, m.stderr
    got = json.loads(m.stdout)
    assert got["E_x"] == ran["E_x"]
    fused = got["estimation"]["sources"]["fused"]["ape_translation_rmse"]
    assert {k: v["ape_translation_rmse"] for k, v in got["estimation"]["sources"].items()} == {
        k: v["ape_translation_rmse"] for k, v in ran["estimation"]["sources"].items()
    }
    assert any("lidar odometry derived from the scans of /scan" in n for n in got["notes"])
    off = json.loads(run("metrics", scans_only, "--json", "-q", "--no-scan-odom").stdout)
    assert off["E_x"] != ran["E_x"] and not any("derived" in n for n in off["notes"])
    # the derived lidar odometry is judged as a source too: its APE is scan-odom's trajectory against
    # the ground truth interpolated at its stamps (numpy), as run takes every source's
    lidar = ran["estimation"]["sources"]["lidar_odom"]
    assert lidar["topic"] == "/odom_scan"
    tum = tmp_path / "lidar.tum"
    assert run("scan-odom", scans_only, "-o", tum, "-q").exit_code == 0
    import numpy as np

    from ddr_replay.logs import open_log

    d = np.loadtxt(tum)
    with open_log(scans_only) as log:
        gt = log.read("/ground_truth")
    at = np.column_stack([np.interp(d[:, 0], gt.t_ns / 1e9, gt.position[:, k]) for k in range(3)])
    assert lidar["ape_translation_rmse"] == pytest.approx(np.sqrt(np.mean(np.sum((d[:, 1:4] - at) ** 2, 1))), rel=1e-6)
    from ddr_replay import pipeline

    scene = pipeline.scene(scans_only)  # what view and figures draw: the derived path too
    assert "lidar_odom" in scene.paths and scene.labels["lidar_odom"] == "/odom_scan"
    # ape's EKF source is run's fused estimate (its published states, so not bit for bit)
    a = run("ape", scans_only, "/ground_truth", "EKF", "--json", "-q", "--association", "interpolate")
    b = run("ape", scans_only, "/ground_truth", "EKF", "--json", "-q", "--association", "interpolate", "--no-scan-odom")
    assert a.exit_code == 0 and b.exit_code == 0, a.stderr + b.stderr
    assert json.loads(a.stdout)["rmse"] == pytest.approx(fused, rel=0.01)
    assert json.loads(b.stdout)["rmse"] != pytest.approx(fused, rel=0.03)
