"""ddr-replay tune: a small search improves its objective, writes every file, is seeded and
resumable, and its configurations repeat through `ekf` and `run`."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.main import app, global_flags_first

pytest.importorskip("optuna")
runner = CliRunner()
LOG = "sample_logs/create3_intelligent_smooth"
HOLDOUT = "sample_logs/create3_intelligent_rugged"
FILES = ("tuned.yaml", "tuned_native.yaml", "report.md", "trials.parquet", "convergence.png", "tasks.jsonl")


def run(*args):
    return runner.invoke(app, global_flags_first([str(a) for a in args]))


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "out"
    result = run("tune", LOG, "-o", out, "--trials", 8, "--seed", 3, "--workers", 1, "--holdout", HOLDOUT, "--json")
    assert result.exit_code == 0, result.stderr
    return out, json.loads(result.stdout)


def test_improves_and_writes_every_file(tuned):
    out, s = tuned
    assert {"objective", "before", "after", "holdout", "trials", "config", "ros_config", "parameters"} <= set(s)
    assert s["objective"] == "ape" and s["trials"] == 8
    assert s["after"] < s["before"]
    assert [h["log"] for h in s["holdout"]] == [HOLDOUT] and {"before", "after"} <= set(s["holdout"][0])
    assert all(
        name in s["parameters"] and {"before", "after"} <= set(s["parameters"][name])
        for name in ("process_noise.vx", "sensor.vo.covariance_scale")
    )
    for name in FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    trials = pd.read_parquet(out / "trials.parquet")
    assert len(trials) == 8 and trials["objective"].min() == pytest.approx(s["after"])
    assert "hold-out" in (out / "report.md").read_text()


def test_ros_file_loads_and_holds_only_robot_localization_keys(tuned):
    from ddr_replay.scenario.robot_localization import load_robot_localization

    out, s = tuned
    cfg = load_robot_localization(out / "tuned.yaml")  # an unknown key is an error there
    assert not [n for n in cfg.notes if "unknown" in n]
    assert "# x: was 0.05" in (out / "tuned.yaml").read_text() or "was 0.05" in (out / "tuned.yaml").read_text()
    result = run("ekf", LOG, "--config", out / "tuned.yaml", "--json")
    assert result.exit_code == 0, result.stderr
    q = s["parameters"]["process_noise.vx"]["after"]
    assert cfg.process_noise_covariance[6, 6] == pytest.approx(q, rel=1e-12)


def test_native_file_repeats_the_reported_ape_through_run(tuned, tmp_path):
    out, s = tuned
    result = run(
        "run", LOG, "--ekf-config", out / "tuned_native.yaml", "-o", tmp_path / "run", "--no-recording", "--no-figures"
    )
    assert result.exit_code == 0, result.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["estimation"]["sources"]["fused"]["ape_translation_rmse"] == pytest.approx(s["after"], rel=1e-9)


def test_seeded_and_resumable(tuned, tmp_path):
    _out, s = tuned
    again = run("tune", LOG, "-o", tmp_path / "b", "--trials", 8, "--seed", 3, "--workers", 2, "--json")
    assert again.exit_code == 0, again.stderr
    other = json.loads(again.stdout)
    assert other["parameters"] == s["parameters"] and other["after"] == s["after"]
    resumed = run("tune", LOG, "-o", tmp_path / "b", "--trials", 8, "--seed", 3, "--workers", 1, "--json")
    assert resumed.exit_code == 0, resumed.stderr
    done = json.loads(resumed.stdout)
    assert done["evaluated"] == 0 and done["trials_per_minute"] is None  # no rate made of nothing evaluated
    assert "every trial resumed from tasks.jsonl" in (tmp_path / "b" / "report.md").read_text()
    clash = run("tune", LOG, "-o", tmp_path / "b", "--trials", 8, "--seed", 4, "--workers", 1)
    assert clash.exit_code == 2 and "another tune" in clash.stderr


def test_dask_gives_what_local_processes_give(tuned, tmp_path):
    """`--scheduler`: the trials run on a Dask cluster, and the seeded search chooses what it chose in
    this process (the batches of 4 do not depend on where they run)."""
    distributed = pytest.importorskip("distributed")
    from ddr_replay import pipeline

    _out, s = tuned
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        dask = pipeline.tune([LOG], tmp_path / "d", trials=8, seed=3, scheduler=client)
    assert dask["executor"].startswith("Dask at ") and dask["trials"] == 8
    assert dask["parameters"] == s["parameters"] and dask["after"] == s["after"]


@pytest.mark.parametrize("objective", ["nis", "nll"])
def test_innovation_objective_without_truth(tmp_path, objective):
    result = run("tune", LOG, "-o", tmp_path / "n", "--objective", objective, "--trials", 4, "--workers", 1, "--json")
    assert result.exit_code == 0, result.stderr
    s = json.loads(result.stdout)
    assert s["after"] <= s["before"] and all(n.startswith("sensor.") for n in s["parameters"])


@pytest.mark.parametrize(
    "args, words",
    [
        (("--params", "process_noise.vxx"), "unknown state"),
        (("--params", "process_noise.vx=1:0"), "LOW < HIGH"),
        (("--params", "sensor.nope.covariance_scale"), "no sensor named"),
        (("--params", "frequency"), "--params"),
        (("--objective", "mse"), "--objective"),
    ],
)
def test_bad_options_are_one_line(tmp_path, args, words):
    result = run("tune", LOG, "-o", tmp_path / "x", "--trials", 2, "--workers", 1, *args)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr


def test_missing_truth_topic_is_one_line(tmp_path):
    result = run("tune", LOG, "-o", tmp_path / "g", "--truth", "/no_such_topic", "--trials", 2, "--workers", 1)
    assert result.exit_code == 2 and "no such topic" in result.stderr


def test_nis_objective_is_log_consistency():
    from types import SimpleNamespace

    import numpy as np

    from ddr_replay.estimation.tuning import innovation_consistency

    rng = np.random.default_rng(0)
    n = 20000
    mask = np.zeros((n, 15), bool)
    mask[:, [6, 7, 11]] = True
    nis = rng.chisquare(3, n)
    nis[:10] = 1e6  # a few outliers barely move it
    status = np.ones(n, np.int64)
    status[10:20] = 2  # rejected: left out
    meas = SimpleNamespace(mask=mask, two_d=np.zeros(n, bool), sensor=np.zeros(n, np.int64), part=np.ones(n, np.int64))
    consistent = innovation_consistency(
        SimpleNamespace(measurements=meas, result=SimpleNamespace(status=status, nis=nis))
    )
    assert consistent < 0.03
    scaled = innovation_consistency(
        SimpleNamespace(measurements=meas, result=SimpleNamespace(status=status, nis=nis / 4))
    )
    assert abs(scaled - np.log(4)) < 0.03


def test_a_log_with_scans_only_is_tuned_as_run_fuses_it(tmp_path):
    """Without a lidar odometry topic, run derives it from /scan; tune's trials did not, so the APE
    it reported (0.0258) was not the one `run --ekf-config tuned_native.yaml` gave (0.0255). Now the
    trials fuse the derived lidar odometry, its covariance scale is searched, and run repeats it."""
    from pathlib import Path

    from tests.helpers import copy_without

    log = copy_without(Path(LOG), tmp_path / "scans_only", {"/odom_rf2o"})
    result = run("tune", log, "-o", tmp_path / "t", "--trials", 4, "--workers", 1, "--json")
    assert result.exit_code == 0, result.stderr
    s = json.loads(result.stdout)
    assert "sensor.lidar.covariance_scale" in s["parameters"]
    again = run(
        "run", log, "--ekf-config", tmp_path / "t" / "tuned_native.yaml", "-o", tmp_path / "r", "--no-recording"
    )
    assert again.exit_code == 0, again.stderr
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["estimation"]["sources"]["fused"]["ape_translation_rmse"] == pytest.approx(s["after"], rel=1e-9)


def test_a_hold_out_without_ground_truth_is_refused(tmp_path):
    """Under ape a hold-out log without ground truth was measured as blanks ('-' before and after, exit
    0); it is now a one-line error naming it."""
    from tests.helpers import write_create3_log

    plain = write_create3_log(tmp_path / "plain.mcap", "mcap")  # /odom, /imu: no ground truth
    result = run("tune", LOG, "--holdout", plain, "-o", tmp_path / "t", "--trials", 2, "--workers", 1)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--holdout plain.mcap: no ground truth" in lines[0]
    assert not (tmp_path / "t").exists()


def test_reading_and_fusing_options_reach_the_trials_and_the_resume_key(tmp_path):
    """tune takes what run takes to read and fuse a log (here --time-offset; likewise --static-tf,
    --no-scan-odom, --salvage): the trials use it, the report's command repeats the tuned value with
    it, and a rerun with another value resumes nothing of the first (it mixed them before: the
    resume key held neither the offsets nor the roles)."""
    import shlex

    out = tmp_path / "t"
    result = run("tune", LOG, "-o", out, "--trials", 3, "--workers", 1, "--time-offset", "/imu=0.01", "--json")
    assert result.exit_code == 0, result.stderr
    s = json.loads(result.stdout)
    assert s["repeat"].endswith("tuned_native.yaml --time-offset /imu=0.01")
    argv = shlex.split(s["repeat"].replace("LOG", LOG))[1:]
    quiet = ("-o", tmp_path / "r", "--no-recording", "--no-figures", "-q")
    again = run(*argv, *quiet)
    assert again.exit_code == 0, again.stderr
    ape = json.loads((tmp_path / "r" / "metrics.json").read_text())["estimation"]["sources"]["fused"]
    assert ape["ape_translation_rmse"] == pytest.approx(s["after"], rel=1e-9)
    plain = run("run", LOG, "--ekf-config", out / "tuned_native.yaml", "-o", tmp_path / "p", *quiet[2:])
    assert plain.exit_code == 0, plain.stderr
    moved = json.loads((tmp_path / "p" / "metrics.json").read_text())["estimation"]["sources"]["fused"]
    assert moved["ape_translation_rmse"] != ape["ape_translation_rmse"]  # the offset mattered
    other = run("tune", LOG, "-o", out, "--trials", 3, "--workers", 1, "--time-offset", "/imu=0.02")
    assert other.exit_code == 2 and "another tune" in other.stderr
