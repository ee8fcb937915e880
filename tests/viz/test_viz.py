"""The Rerun recording (read back without a viewer) and the static figures."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.viz.recording import write_recording
from ddr_replay.viz.scene import Path2D, Scene, Series, gaps

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_intelligent_vo_failure"


def chunks(path):
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    out = {}
    for chunk in reader.stream().to_chunks():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return reader, out


def verify(path):
    rerun = Path(sys.executable).with_name("rerun")
    proc = subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("viz") / "run.rrd"
    sc = pipeline.scene(SAMPLE)
    info = write_recording(sc, out)
    return out, sc, info


def test_recording_reads_back_with_the_replays_arrays(recording):
    out, sc, info = recording
    verify(out)
    reader, data = chunks(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    for entity in (
        "/world/reference",
        "/world/fused/path",
        "/world/fused/pose",
        "/world/ground_truth/path",
        "/world/visual_odom/pose",
        "/world/fused/covariance",
        "/errors/pose/x",
        "/errors/velocity/v",
        "/velocity/v/command",
        "/velocity/v/logged",
        "/rbf/w_v/w0",
        "/nis/vo_twist",
        "/dropout/visual_odom",
    ):
        assert entity in data, entity
    # values: the fused path's poses are the EKF's positions shifted to the local origin
    ox, oy = info["origin"]
    batches = data["/world/fused/pose"]
    xy = np.array([row[0] for b in batches for row in b.column("Points2D:positions").to_pylist()], float)
    fused = sc.paths["fused"]
    np.testing.assert_allclose(xy[:, 0], (fused.x - ox).astype(np.float32), atol=1e-6)
    np.testing.assert_allclose(xy[:, 1], (fused.y - oy).astype(np.float32), atol=1e-6)
    # both timelines, in nanoseconds
    batch = data["/errors/velocity/v"][0]
    assert {"log_time", "time"} <= set(batch.schema.names)
    log_time = batch.column("log_time").cast("int64").to_numpy()
    duration = batch.column("time").cast("int64").to_numpy()
    s = sc.series["errors/velocity"]
    np.testing.assert_array_equal(log_time, s.t_ns[: log_time.size])
    np.testing.assert_array_equal(duration, s.t_ns[: log_time.size] - sc.start_ns)
    values = np.array([row[0] for row in batch.column("Scalars:scalars").to_pylist()], float)
    np.testing.assert_allclose(values, s.values[: log_time.size, 0])


def test_vo_dropout_is_marked(recording):
    _out, sc, _info = recording
    (gap,) = sc.dropouts["/visual_odom"]
    assert (gap[1] - gap[0]) / 1e9 == pytest.approx(10.0, abs=0.2)  # lost from 30 s to 40 s


def test_any_log_without_a_controller(tmp_path, shared_data):
    out = tmp_path / "neato.rrd"
    info = pipeline.view(shared_data / "comprobo24/drive_square", save=out)
    verify(out)
    _r, data = chunks(out)
    assert "/world/wheel_odom/path" in data and "/commands/cmd_vel/v" in data
    assert "/errors/pose/x" not in data  # no reference known: no tracking errors
    assert info["three_d"] is False


def test_three_d_view_when_the_robot_climbs(tmp_path):
    t = (np.arange(200) * 1e8).astype(np.int64) + 10**18
    z = np.linspace(0, 1.0, 200)
    sc = Scene(
        name="ramp",
        start_ns=int(t[0]),
        paths={"fused": Path2D(t, np.cos(z), np.sin(z), z, z)},
        series={"errors/pose": Series(t, np.zeros((200, 3)), ("x", "y", "theta"))},
    )
    info = write_recording(sc, tmp_path / "ramp.rrd")
    assert info["three_d"]
    _r, data = chunks(tmp_path / "ramp.rrd")
    assert "/world3d/fused" in data


def test_gaps():
    t = np.array([0, 100, 200, 900, 1000]) * 1_000_000
    assert gaps(t, 0.1) == [(200_000_000, 900_000_000)]


def test_figures(tmp_path):
    fbl = SAMPLE.parent / "create3_fbl_rugged"
    ic = SAMPLE.parent / "create3_intelligent_rugged"
    written = pipeline.figures([fbl, ic], tmp_path / "figs")
    assert [Path(p).name for p in written] == ["trajectory.png", "velocity_errors.png"]
    for p in written:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pdf = pipeline.figures([fbl], tmp_path / "pdf", fmt="pdf")
    assert Path(pdf[0]).read_bytes()[:4] == b"%PDF"
    from ddr_replay.errors import OutputError

    with pytest.raises(OutputError, match="`force`"):
        pipeline.figures([fbl], tmp_path / "figs")


def test_view_cli_without_display(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from cli.main import app

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    runner = CliRunner()
    result = runner.invoke(app, ["view", str(SAMPLE)])
    assert result.exit_code == 2 and "--save FILE.rrd" in result.stderr
    out = tmp_path / "x.rrd"
    result = runner.invoke(app, ["view", str(SAMPLE), "--save", str(out)])
    assert result.exit_code == 0 and f"open it with: rerun {out}" in result.stderr
    again = runner.invoke(app, ["view", str(SAMPLE), "--save", str(out)])
    assert again.exit_code == 2 and "--force" in again.stderr


def test_figures_of_a_log_without_poses(tmp_path):
    """An IMU-only log (the shared abitobot bag) has no path to draw: the figure says so, and
    matplotlib's warning about an empty legend, which reached the user, is not raised."""
    import warnings

    from ddr_replay.viz.figures import write_figures

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (written,) = write_figures([Scene(name="imu only", start_ns=0)], tmp_path)
    assert Path(written).name == "trajectory.png" and Path(written).read_bytes()[:4] == b"\x89PNG"
