"""Sweeps: grids, parameter changes, the local and Dask executors, resuming, failing tasks."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ddr_replay import pipeline
from ddr_replay.batch.grid import grid_of, load_grid
from ddr_replay.errors import ConfigError
from ddr_replay.scenario.native import with_ekf_changes
from ddr_replay.scenario.presets import load_preset

RUGGED_IC = "sample_logs/create3_intelligent_rugged"
RUGGED_FBL = "sample_logs/create3_fbl_rugged"
SOFT_FBL = "sample_logs/create3_fbl_soft.mcap"


def same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    a, b = (f.drop(columns="elapsed_s").sort_values("task").reset_index(drop=True) for f in (a, b))
    pd.testing.assert_frame_equal(a, b)


def test_grid_is_the_product_then_the_listed_points(tmp_path):
    grid = grid_of(
        {
            "grid": {"controller.eta": [0.0, 0.4, 0.8], "ekf.process_noise.vx": [0.01, 0.1]},
            "points": [{"fault": "vo:drop:20-35"}],
            "rank": "E_x",
        },
        tmp_path / "g.yaml",
    )
    assert len(grid.points) == 3 * 2 + 1
    assert grid.points[0] == {"controller.eta": 0.0, "ekf.process_noise.vx": 0.01}
    assert grid.points[1] == {"controller.eta": 0.0, "ekf.process_noise.vx": 0.1}
    assert grid.points[-1] == {"fault": "vo:drop:20-35"}
    assert grid.parameters == ["controller.eta", "ekf.process_noise.vx", "fault"] and grid.rank == "E_x"


@pytest.mark.parametrize(
    "doc, message",
    [
        ({"grid": {"eta": [0.1]}}, "names no stage"),
        ({"grid": {"controler.eta": [0.1]}}, "did you mean controller"),
        ({"grid": {"controller.eta": []}}, "non-empty list"),
        ({"grid": {"metrics.window": [1]}}, "the metrics take"),
        ({"grids": {}}, "did you mean grid"),
        ({}, "no points"),
    ],
)
def test_bad_grids_name_the_file(tmp_path, doc, message):
    path = tmp_path / "g.yaml"
    path.write_text(json.dumps(doc))  # JSON is YAML
    with pytest.raises(ConfigError) as err:
        load_grid(path)
    assert message in str(err.value) and str(path) in str(err.value)


def test_a_grid_takes_every_metric_option_a_run_configuration_takes(tmp_path):
    from ddr_replay.pipeline.run_config import METRIC_KEYS as RUN_METRIC_KEYS

    path = tmp_path / "g.yaml"
    path.write_text(json.dumps({"grid": {"metrics.max_gap_s": [0.1, 0.3], "metrics.tolerance_s": [0.02]}}))
    assert len(load_grid(path).points) == 2
    from ddr_replay.batch.grid import METRIC_KEYS as GRID_METRIC_KEYS

    assert set(GRID_METRIC_KEYS) == RUN_METRIC_KEYS


def test_ekf_changes():
    paper = load_preset("paper")
    changed = with_ekf_changes(
        paper,
        {
            "process_noise.vx": 0.5,
            "sensor.vo.fuse": ["vx", "vyaw"],
            "sensor.lidar.enabled": False,
            "sensor.wheel.covariance_scale": 4.0,
        },
    )
    assert np.asarray(changed.process_noise_covariance)[6, 6] == 0.5
    assert np.asarray(changed.process_noise_covariance)[0, 0] == np.asarray(paper.process_noise_covariance)[0, 0]
    assert [s.label for s in changed.sensors] == ["wheel", "vo", "imu"]
    vo = changed.sensors[1]
    assert [i for i, on in enumerate(vo.update_vector) if on] == [6, 11]
    assert changed.sensors[0].covariance.scale == 4.0
    with pytest.raises(ConfigError, match="no sensor named 'camera' \\(sensors: wheel, lidar, vo, imu\\)"):
        with_ekf_changes(paper, {"sensor.camera.fuse": ["x"]})
    with pytest.raises(ConfigError, match="did you mean vyaw"):
        with_ekf_changes(paper, {"process_noise.vyw": 1.0})


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    grid = root / "grid.yaml"
    grid.write_text(
        "grid:\n  ekf.sensor.vo.enabled: [true, false]\n  controller.eta: [0.0, 0.8]\n"
        "points:\n  - {fault: 'vo:drop:20-35'}\n"
    )
    summary = pipeline.sweep([RUGGED_IC, RUGGED_FBL], grid, root / "out", workers=2)
    return root, grid, summary, pd.read_parquet(root / "out" / "results.parquet")


def test_sweep_results_table(local_sweep):
    root, _grid, summary, results = local_sweep
    assert summary["tasks"] == 10 and summary["ran"] == 10 and summary["failed"] == 0
    assert summary["executor"] == "2 local processes"
    assert len(results) == 10 and results["error"].isna().all()
    for column in (
        "log",
        "task",
        "ekf.sensor.vo.enabled",
        "controller.eta",
        "fault",
        "E_x",
        "E_theta",
        "E_omega",
        "cmd_v_rmse",
        "ape_fused",
        "ape_visual_odom",
        "ekf_used",
        "ekf_rejected",
        "elapsed_s",
    ):
        assert column in results, column
    ic = results[results["log"] == RUGGED_IC]
    base = ic[(ic["ekf.sensor.vo.enabled"] == True) & (ic["controller.eta"] == 0.8)].iloc[0]  # noqa: E712
    no_vo = ic[(ic["ekf.sensor.vo.enabled"] == False) & (ic["controller.eta"] == 0.8)].iloc[0]  # noqa: E712
    dropped = ic[ic["fault"] == "vo:drop:20-35"].iloc[0]
    # The log's 1140 visual-odometry messages (15 Hz) are all fused, or none, or all but 15 s of them.
    assert base["ekf_used"] - no_vo["ekf_used"] == 1140
    assert 224 <= base["ekf_used"] - dropped["ekf_used"] <= 226
    # The logged commands come back at the logged learning rate, and not at another one.
    assert base["cmd_v_rmse"] < 1e-9
    assert ic[(ic["ekf.sensor.vo.enabled"] == True) & (ic["controller.eta"] == 0.0)].iloc[0]["cmd_v_rmse"] > 1e-4  # noqa: E712
    text = (root / "out" / "summary.md").read_text()
    assert "ranked by the mean E_theta" in text and "only the re-simulated commands change" in text
    assert (root / "out" / "sweep.png").is_file()


def test_sweep_resumes_where_it_stopped(local_sweep, tmp_path):
    root, grid, _summary, full = local_sweep
    out = tmp_path / "out"
    out.mkdir()
    lines = (root / "out" / "tasks.jsonl").read_text().splitlines()
    (out / "tasks.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][: len(lines[4]) // 2])  # stopped mid-line
    summary = pipeline.sweep([RUGGED_IC, RUGGED_FBL], grid, out, workers=1)
    assert summary["resumed"] == 4 and summary["ran"] == 6
    same_rows(pd.read_parquet(out / "results.parquet"), full)
    again = pipeline.sweep([RUGGED_IC, RUGGED_FBL], grid, out, workers=1)
    assert again["ran"] == 0 and again["resumed"] == 10


def test_a_failing_task_does_not_stop_the_sweep(tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(Path(SOFT_FBL).read_bytes()[:700_000])  # truncated: its index is gone
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  ekf.sensor.wheel.covariance_scale: [1.0, 10.0]\n")
    summary = pipeline.sweep([cut, SOFT_FBL], grid, tmp_path / "out", workers=1)
    assert summary["tasks"] == 4 and summary["failed"] == 2
    results = pd.read_parquet(tmp_path / "out" / "results.parquet")
    bad = results[results["log"] == str(cut)]
    assert bad["error"].str.contains("damaged or truncated").all()
    assert results[results["log"] == SOFT_FBL]["error"].isna().all()
    assert "## Failed tasks" in (tmp_path / "out" / "summary.md").read_text()
    # Recorded failures are skipped on a rerun, unless asked for again.
    assert pipeline.sweep([cut, SOFT_FBL], grid, tmp_path / "out", workers=1)["ran"] == 0
    assert pipeline.sweep([cut, SOFT_FBL], grid, tmp_path / "out", workers=1, retry_failed=True)["ran"] == 2


def test_dask_gives_what_local_processes_give(local_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    _root, grid, _summary, local = local_sweep
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        summary = pipeline.sweep([RUGGED_IC, RUGGED_FBL], grid, tmp_path / "out", scheduler=client)
    assert summary["executor"].startswith("Dask at ") and summary["ran"] == 10
    same_rows(pd.read_parquet(tmp_path / "out" / "results.parquet"), local)


def test_closed_loop_point_reproduces_the_other_sample_log(tmp_path):
    """create3_fbl_rugged and create3_intelligent_rugged share their seed: the intelligent log's
    closed loop run again with the FBL controller is the FBL log, metric for metric."""
    grid = tmp_path / "grid.yaml"
    grid.write_text("points:\n  - {simulate.controller: fbl}\n")
    pipeline.sweep([RUGGED_IC], grid, tmp_path / "out", workers=1)
    row = pd.read_parquet(tmp_path / "out" / "results.parquet").iloc[0]
    fbl = pipeline.metrics(RUGGED_FBL)
    for name in ("E_x", "E_y", "E_theta", "E_v", "E_omega"):
        assert row[name] == pytest.approx(fbl[name], abs=1e-6)


def test_simulate_needs_a_simulated_log(shared_data, tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  simulate.floor: [soft]\n")
    summary = pipeline.sweep([shared_data / "comprobo24" / "drive_square"], grid, tmp_path / "out", workers=1)
    assert summary["failed"] == 1
    error = pd.read_parquet(tmp_path / "out" / "results.parquet").iloc[0]["error"]
    assert "carries no scenario" in error


def test_output_folder_of_something_else_needs_force(tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  controller.eta: [0.4]\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(Exception, match="holds something else than a sweep"):
        pipeline.sweep([RUGGED_FBL], grid, out, workers=1)
    shutil.rmtree(out)


def test_a_grid_parameter_takes_values_of_one_kind_a_fault_one_spec_or_several():
    # one spec or a list of them is one kind for fault (the results table writes lists as JSON text)
    doc = {"points": [{"fault": "vo:drop:20-35"}, {"fault": ["vo:drop:20-35", "imu:noise:0.02"]}]}
    assert len(grid_of(doc, Path("g.yaml")).points) == 2
    with pytest.raises(ConfigError, match=r"values of different kinds \('10' is text, 10 is a number\)"):
        grid_of({"grid": {"ekf.sensor.vo.covariance_scale": ["10", 10]}}, Path("g.yaml"))
