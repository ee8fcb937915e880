"""Logs without a known reference: metrics and run report what they can and say what they skipped;
``--reference fit`` shows the fitted circle and its residual, and refuses a path that is not a circle;
a log shorter than the steady-state window keeps what could be computed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from cli.main import FIT_HELP, app, global_flags_first
from ddr_replay.control.references import (
    FIT_MAX_HEADING_RMS,
    FIT_MAX_RADIAL_REL,
    FIT_MIN_REVOLUTIONS,
    Circle,
    ReferenceFitError,
    circle_fit,
)
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.writer import LogWriter
from tests.helpers import DT, T0, write_create3_log

runner = CliRunner()
RUGGED_IC = "sample_logs/create3_intelligent_rugged"
SCENARIO_CIRCLE = {"cx": 0.0, "cy": 0.5, "r": 0.5, "omega": 0.5}  # that log's scenario's reference


def run(*args):
    return runner.invoke(app, global_flags_first([str(a) for a in args]))


def _without_custom_data(text: str) -> str:
    doc = yaml.safe_load(text)
    doc.get("rosbag2_bagfile_information", doc).pop("custom_data")
    return yaml.safe_dump(doc)


@pytest.fixture(scope="module")
def stripped(tmp_path_factory):
    """The rugged sample log with its scenario taken out (of metadata.yaml and of the copy of it in
    the MCAP file's rosbag2 metadata record): a plain recording of a circle, with motion capture."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from ddr_replay.logs import open_log

    src = Path(RUGGED_IC)
    out = tmp_path_factory.mktemp("plain") / "circle"
    out.mkdir()
    name = f"{src.name}.mcap"
    (out / "metadata.yaml").write_text(_without_custom_data((src / "metadata.yaml").read_text()))
    with open(src / name, "rb") as fin, open(out / name, "wb") as fout:
        reader = make_reader(fin)
        header = reader.get_header()
        writer = Writer(fout)
        writer.start(header.profile, header.library)
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                if schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence
            )
        fin.seek(0)
        for record in make_reader(fin).iter_metadata():
            data = dict(record.metadata)
            if "serialized_metadata" in data:
                data["serialized_metadata"] = _without_custom_data(data["serialized_metadata"])
            writer.add_metadata(record.name, data)
        writer.finish()
    with open_log(out) as log:
        assert log.scenario is None and log.format == "rosbag2"
    return out


@pytest.fixture(scope="module")
def square(tmp_path_factory):
    """Wheel odometry of a 1 m square driven at 0.2 m/s with in-place turns at 0.5 rad/s; no scenario."""
    path = tmp_path_factory.mktemp("square") / "square"
    poses = []
    x = y = yaw = 0.0
    for _side in range(4):
        for _ in range(int(5.0 / (DT / 1e9))):
            poses.append((x, y, yaw, 0.2, 0.0))
            x, y = x + 0.2 * DT / 1e9 * np.cos(yaw), y + 0.2 * DT / 1e9 * np.sin(yaw)
        for _ in range(int(np.pi / 2 / 0.5 / (DT / 1e9))):
            poses.append((x, y, yaw, 0.0, 0.5))
            yaw += 0.5 * DT / 1e9
    cov = np.diag([1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-4]).reshape(-1)
    with LogWriter(path, storage="mcap") as w:
        f = MessageFactory(w.ts)
        for i, (px, py, pyaw, v, wz) in enumerate(poses):
            t = T0 + i * DT
            w.write("/odom", t, f.odometry_2d(t, px, py, pyaw, v, wz, pose_covariance=cov, twist_covariance=cov))
            w.write("/cmd_vel", t + 20, f.twist((v, 0.0, 0.0), (0.0, 0.0, wz)))
    return path


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """A 5-second simulated run: shorter than one revolution of its reference (12.6 s)."""
    path = tmp_path_factory.mktemp("short") / "short5"
    result = run("-q", "simulate", "-o", path, "--duration", "5")
    assert result.exit_code == 0, result.stderr
    return path


def test_metrics_without_a_reference_reports_the_estimation_and_skips_tracking(stripped):
    result = run("metrics", stripped, "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert "E_x" not in data and "window" not in data and "reference" not in data  # nothing fitted
    assert set(data["estimation"]["sources"]) == {"wheel_odom", "lidar_odom", "visual_odom", "fused"}
    assert data["estimation"]["ground_truth"] == "/ground_truth"
    [reason] = data["skipped"]
    assert reason.startswith("tracking metrics: no reference is known") and "--reference circle:cx,cy,r,omega" in reason
    text = run("metrics", stripped)
    assert text.exit_code == 0 and "skipped: tracking metrics: no reference is known" in text.stdout


def test_metrics_with_a_reference_lists_nothing_skipped():
    data = json.loads(run("metrics", RUGGED_IC, "--json").stdout)
    assert data["skipped"] == [] and "reference_fit" not in data and data["reference"]["kind"] == "circle"


def test_a_gate_without_tracking_metrics_says_why(stripped):
    result = run("metrics", stripped, "--fail-if", "E_x>0.05")
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and "no tracking metric to check" in line and "--reference" in line


def test_table_of_a_log_without_a_reference_is_one_line(stripped):
    result = run("table", stripped, RUGGED_IC)
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and str(stripped) in line and "no reference is known" in line


def test_control_without_a_reference_is_one_line_naming_the_option(stripped):
    result = run("control", stripped)
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and "no reference is known" in line and "--reference" in line
    assert "Traceback" not in result.output


def test_run_without_a_reference_writes_what_it_can(stripped, tmp_path):
    out = tmp_path / "run"
    result = run("run", stripped, "-o", out, "--no-recording", "--no-figures", "-q")
    assert result.exit_code == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert "E_x" not in metrics and "fused" in metrics["estimation"]["sources"]
    [reason] = metrics["skipped"]
    assert reason.startswith("controller re-simulation and tracking metrics: no reference is known")
    assert not (out / "control.parquet").exists() and (out / "fused.parquet").is_file()
    assert "## Tracking metrics" not in (out / "report.md").read_text()


def test_fit_gives_the_scenarios_circle_and_its_residual(stripped):
    result = run("metrics", stripped, "--reference", "fit", "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    fit = data["reference_fit"]
    # the fit sees the fused estimate, which drifts (its APE on this log: 4.4 cm): the centre within that
    for key, value in SCENARIO_CIRCLE.items():
        assert fit[key] == pytest.approx(value, abs=0.02 if key == "omega" else 0.045), key
    # The path converges onto the circle from its start: a residual of a few cm, under the 15 % refusal.
    assert 0 < fit["rms_residual_m"] < 0.075 and fit["rms_residual_rel"] == pytest.approx(
        fit["rms_residual_m"] / fit["r"]
    )
    assert fit["revolutions"] > 5 and fit["heading_rms_rad"] < FIT_MAX_HEADING_RMS
    assert data["reference"]["kind"] == "circle" and data["reference"]["r"] == pytest.approx(fit["r"])
    assert isinstance(data["E_x"], float) and not any(s.startswith("tracking") for s in data["skipped"])
    assert "RMS radial residual" in data["notes"][0]


def test_run_with_fit_reports_the_circle(stripped, tmp_path):
    out = tmp_path / "fit"
    result = run("run", stripped, "-o", out, "--reference", "fit", "--no-recording", "--no-figures", "-q")
    assert result.exit_code == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    fit = metrics["reference_fit"]
    report = (out / "report.md").read_text()
    assert f"r {fit['r']:.3f} m" in report and f"RMS radial residual {fit['rms_residual_m']:.4f} m" in report
    assert "## Tracking metrics" in report and metrics["skipped"] == []


def test_fit_refuses_a_square(square):
    result = run("metrics", square, "--reference", "fit")
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and "is not a circle" in line and "heading" in line
    assert "% of r" in line and "RMS radial residual" in line and "15% of r" in line
    # Without --reference, the same log gives what it has and no fit.
    plain = run("metrics", square, "--json")
    assert plain.exit_code == 0, plain.stderr
    assert "E_x" not in json.loads(plain.stdout)


def test_fit_refuses_a_straight_line(tmp_path):
    line_log = write_create3_log(tmp_path / "line", "mcap", n=60)  # /odom along y = 1, no scenario
    for command in ("metrics", "control"):
        result = run(command, line_log, "--reference", "fit", "--state", "wheel_odom")
        assert result.exit_code == 2, command
        message = result.stderr.strip()
        assert "\n" not in message and "is not a circle" in message and "revolution" in message


def test_the_real_square_without_and_with_fit(shared_data):
    log = shared_data / "comprobo24" / "drive_square"
    result = run("metrics", log, "--json", "--truth", "/odom")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert "E_x" not in data and data["estimation"]["ground_truth"] == "/odom"
    assert [s.split(":")[0] for s in data["skipped"]] == ["tracking metrics"]
    fit = run("metrics", log, "--reference", "fit")
    assert fit.exit_code == 2
    line = fit.stderr.strip()
    assert "\n" not in line and "not a circle (heading)" in line and "(10.3% of r)" in line


def test_circle_fit_rule_on_arrays():
    t = np.linspace(0, 20, 401)
    ref = Circle(1.0, -2.0, 0.8, 0.4, 0.3).at(t)
    fitted, quality = circle_fit(t, ref.x, ref.y, ref.theta)
    assert fitted.r == pytest.approx(0.8) and quality["rms_residual_m"] < 1e-9 and quality["heading_rms_rad"] < 1e-9
    assert quality["revolutions"] == pytest.approx(0.4 * 20 / (2 * np.pi))
    # Less than half a revolution of the same circle is refused.
    short = t < 0.4 * np.pi / 0.4
    with pytest.raises(ReferenceFitError, match=r"\(revolutions\)"):
        circle_fit(t[short], ref.x[short], ref.y[short], ref.theta[short])
    # A circle driven backwards at the wrong heading: refused on the heading alone.
    with pytest.raises(ReferenceFitError, match=r"\(heading\)"):
        circle_fit(t, ref.x, ref.y, ref.theta + np.pi)
    # A perfectly straight line: no finite circle.
    with pytest.raises(ReferenceFitError, match="not a circle"):
        circle_fit(t, 0.1 * t, 0 * t)
    # A path that never moves (an IMU alone, a turn on the spot): said so, not "inf% of r".
    with pytest.raises(ReferenceFitError, match=r"does not move \(it stays within 0.004 m of its start\)"):
        circle_fit(t, 0.004 * np.sin(t), 0 * t, t)


def test_help_states_the_fit_thresholds():
    assert f"{FIT_MAX_RADIAL_REL:.0%} of r" in FIT_HELP and f"{FIT_MAX_HEADING_RMS:g} rad" in FIT_HELP
    assert FIT_MIN_REVOLUTIONS == 0.5 and "half a revolution" in FIT_HELP


def test_a_short_log_skips_the_tracking_metrics_with_the_window(short, tmp_path):
    result = run("metrics", short, "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert "E_x" not in data and "fused" in data["estimation"]["sources"]
    assert data["controller"]["preset"] == "create3"  # what describes the re-simulation is kept
    [reason] = data["skipped"]
    assert "steady-state window [12.566, 5.000] s" in reason and "covers [0.000, 5.000] s" in reason
    assert "--steady-from" in reason
    # An explicit window inside the run gives the metrics.
    inside = json.loads(run("metrics", short, "--json", "--steady-from", "2").stdout)
    assert isinstance(inside["E_x"], float) and inside["skipped"] == []
    out = tmp_path / "run"
    ran = run("run", short, "-o", out, "--no-recording", "-q")
    assert ran.exit_code == 0, ran.stderr
    assert {p.name for p in out.iterdir()} >= {
        "report.md",
        "metrics.json",
        "fused.parquet",
        "control.parquet",
        "config.json",
        "trajectory.png",
    }
    metrics = json.loads((out / "metrics.json").read_text())
    # run has no window flags: its advice names the run configuration's settings, and they work
    words = reason.replace("--steady-from and --steady-to", "[metrics] steady_from and [metrics] steady_to")
    assert words != reason and "E_x" not in metrics and metrics["skipped"] == [words]
    report = (out / "report.md").read_text()
    assert "## Skipped" in report and "steady-state window [12.566, 5.000] s" in report
    assert "## Controller re-simulation" in report and "## Tracking metrics" not in report
    config = tmp_path / "window.toml"
    config.write_text("[metrics]\nsteady_from = 2.0\n")
    ran = run("run", short, "--config", config, "-o", tmp_path / "windowed", "--no-recording", "--no-figures", "-q")
    assert ran.exit_code == 0, ran.stderr
    windowed = json.loads((tmp_path / "windowed" / "metrics.json").read_text())
    assert windowed["E_x"] == inside["E_x"] and windowed["skipped"] == []


CIRCLE_SAMPLES = sorted(
    p.name
    for p in Path("sample_logs").iterdir()
    if p.name.startswith(("create3", "bumperbot")) and "figure8" not in p.name
)


@pytest.mark.parametrize("log", CIRCLE_SAMPLES)
def test_every_sample_log_passes_the_fit(log):
    """The thresholds leave room on every bundled circle run (README: at most 12 % of r, 0.17 rad)."""
    from ddr_replay import pipeline

    data = pipeline.metrics(Path("sample_logs") / log, reference="fit")
    fit = data["reference_fit"]
    assert fit["rms_residual_rel"] < 0.125 and fit["heading_rms_rad"] < 0.18 and fit["revolutions"] > 3
    assert isinstance(data["E_x"], float)


def test_the_figure_eight_sample_is_refused_as_a_circle():
    from ddr_replay import pipeline
    from ddr_replay.control.references import ReferenceFitError

    with pytest.raises(ReferenceFitError, match="not a circle"):
        pipeline.metrics(Path("sample_logs") / "create3_figure8_delayed", reference="fit")
