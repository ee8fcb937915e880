"""ddr-replay sweep on the command line."""

from __future__ import annotations

import json

import pandas as pd
from typer.testing import CliRunner

from cli.main import app, global_flags_first

runner = CliRunner()


def run(*args):
    return runner.invoke(app, global_flags_first([str(a) for a in args]))


def test_sweep_json_and_files(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text('rank = "ape_fused"\n\n[grid]\n"ekf.sensor.lidar.covariance_scale" = [1.0, 1000.0]\n')
    out = tmp_path / "out"
    result = run(
        "sweep", "sample_logs/create3_intelligent_rugged", "--grid", grid, "-o", out, "--workers", "1", "--json"
    )
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert {"tasks", "ran", "resumed", "failed", "executor", "elapsed_s", "rank", "out_dir", "ranking"} <= set(summary)
    assert summary["tasks"] == 2 and summary["rank"] == "ape_fused"
    ranking = summary["ranking"]
    assert [r["logs"] for r in ranking] == [1, 1] and ranking[0]["mean"] <= ranking[1]["mean"]
    results = pd.read_parquet(out / "results.parquet")
    assert sorted(results["ekf.sensor.lidar.covariance_scale"]) == [1.0, 1000.0]
    again = run("sweep", "sample_logs/create3_intelligent_rugged", "--grid", grid, "-o", out)
    assert again.exit_code == 0 and "resuming: 2 of 2 tasks already done" in again.stderr


def test_bad_grid_is_one_line(tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  controller.etaa: [0.1]\n")
    result = run("sweep", "sample_logs/create3_fbl_rugged", "--grid", grid, "-o", tmp_path / "out")
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and str(grid) in line and "did you mean eta" in line


def test_unreachable_scheduler_is_one_line(tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  controller.eta: [0.1]\n")
    result = run(
        "sweep",
        "sample_logs/create3_fbl_rugged",
        "--grid",
        grid,
        "-o",
        tmp_path / "out",
        "--scheduler",
        "tcp://127.0.0.1:1",
    )
    assert result.exit_code == 2
    assert "cannot connect" in result.stderr and "Traceback" not in result.output


def test_a_closed_loop_setting_that_cannot_be_is_refused_before_anything_is_written(tmp_path):
    # simulate.* values were checked by each task, after results.parquet and summary.md were written
    grid = tmp_path / "g.yaml"
    grid.write_text("points:\n  - {simulate.floor: lava}\n  - {simulate.duration_s: 5}\n")
    out = tmp_path / "sw"
    result = run("sweep", "sample_logs/create3_fbl_rugged", "--grid", grid, "-o", out)
    assert result.exit_code == 2
    assert "simulate.floor 'lava': choose one of smooth, rugged, soft" in result.stderr
    assert not out.exists()


def test_a_rerun_that_reads_the_log_differently_or_a_replaced_log_resumes_nothing(tmp_path):
    """The task ids held the log's path, the point and the configuration, not the reading options nor
    the log's files: a rerun with another --role, or on a log replaced at the same path, resumed the
    old values and ranked them as the new setting's."""
    import os
    import shutil

    log = tmp_path / "log"
    shutil.copytree("sample_logs/create3_fbl_rugged", log)
    grid = tmp_path / "g.yaml"
    grid.write_text("grid:\n  ekf.process_noise.vx: [0.01]\n")
    out = tmp_path / "sw"
    assert run("-q", "sweep", log, "--grid", grid, "-o", out, "--workers", 1).exit_code == 0
    assert "resuming: 1 of 1" in run("sweep", log, "--grid", grid, "-o", out, "--workers", 1).stderr
    other = run("sweep", log, "--grid", grid, "-o", out, "--workers", 1, "--role", "visual_odom=/odom_rf2o")
    assert other.exit_code == 2 and "holds another sweep" in other.stderr
    storage = next(log.glob("*.mcap"))
    st = storage.stat()
    os.utime(storage, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the log written again
    replaced = run("sweep", log, "--grid", grid, "-o", out, "--workers", 1)
    assert replaced.exit_code == 2 and "holds another sweep" in replaced.stderr


def test_a_task_that_ran_without_the_rank_metric_is_not_counted_failed(tmp_path):
    # a log shorter than the steady-state window has no E_theta: the task did not fail, and says why
    from ddr_replay.simulation import SimulationConfig, simulate

    log = tmp_path / "short"
    simulate(SimulationConfig(duration_s=6.0, seed=3), log)
    grid = tmp_path / "g.yaml"
    grid.write_text("grid:\n  ekf.process_noise.vx: [0.01]\nrank: E_theta\n")
    result = run("sweep", log, "--grid", grid, "-o", tmp_path / "sw", "--workers", 1, "--json")
    assert result.exit_code == 0, result.stderr
    [entry] = json.loads(result.stdout)["ranking"]
    assert (entry["failed"], entry["unmeasured"], entry["logs"], entry["mean"]) == (0, 1, 0, None)
    summary = (tmp_path / "sw" / "summary.md").read_text()
    assert "## Tasks without E_theta" in summary and "steady-state window" in summary


def test_a_grid_fault_names_sensors_as_ekf_fault_does(tmp_path):
    # resolved as the tasks resolve them: the paper preset's auto1 is odom1 on this log (its kind);
    # the check before the sweep had refused odom1 and let auto1 through to fail in every task
    grid = tmp_path / "g.yaml"
    grid.write_text("points:\n  - {fault: 'odom1:drop:20-35'}\n")
    ok = run("-q", "sweep", "sample_logs/create3_fbl_rugged", "--grid", grid, "-o", tmp_path / "a", "--workers", 1)
    assert ok.exit_code == 0, ok.stderr
    grid.write_text("points:\n  - {fault: 'auto1:drop:20-35'}\n")
    bad = run("sweep", "sample_logs/create3_fbl_rugged", "--grid", grid, "-o", tmp_path / "b", "--workers", 1)
    assert bad.exit_code == 2 and "no fused sensor 'auto1'" in bad.stderr and not (tmp_path / "b").exists()


def test_a_log_named_by_its_metadata_is_identified_by_its_storage(tmp_path):
    # given as LOG/metadata.yaml, the identity was metadata.yaml's alone: a storage replaced beside it resumed
    import os
    import shutil

    log = tmp_path / "log"
    shutil.copytree("sample_logs/create3_fbl_rugged", log)
    grid = tmp_path / "g.yaml"
    grid.write_text("grid:\n  ekf.process_noise.vx: [0.01]\n")
    out = tmp_path / "sw"
    assert run("-q", "sweep", log / "metadata.yaml", "--grid", grid, "-o", out, "--workers", 1).exit_code == 0
    storage = next(log.glob("*.mcap"))
    st = storage.stat()
    os.utime(storage, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    replaced = run("sweep", log / "metadata.yaml", "--grid", grid, "-o", out, "--workers", 1)
    assert replaced.exit_code == 2 and "holds another sweep" in replaced.stderr
