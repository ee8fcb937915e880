"""The bundled sample logs: regenerated bit for bit, holding what their README says, and replayed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ddr_replay import pipeline

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def generator():
    spec = importlib.util.spec_from_file_location("sample_generate", SAMPLES / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def tree(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {path.name: path.read_bytes()}
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("name", ["create3_fbl_smooth", "create3_intelligent_rugged", "create3_fbl_soft.mcap"])
def test_regenerates_bit_for_bit(tmp_path, name):
    gen = generator()
    (written,) = gen.generate(tmp_path, [name])
    if gen.numerics() == gen.GENERATED_WITH:
        assert tree(written) == tree(SAMPLES / name)
    elif tree(written) != tree(SAMPLES / name):
        # Other numpy kernels round differently in the last bits (they dispatch on the CPU): the
        # same code must still write the same messages, to far below any sensor's resolution.
        assert_same_messages(written, SAMPLES / name)


def assert_same_messages(a: Path, b: Path) -> None:
    from ddr_replay.logs import open_log

    with open_log(a) as la, open_log(b) as lb:
        assert la.topic_types() == lb.topic_types()
        assert la.scenario == lb.scenario
        for topic in la.topic_types():
            ra, rb = la.read(topic, time="log"), lb.read(topic, time="log")
            for key, value in vars(ra).items():
                if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
                    np.testing.assert_allclose(value, getattr(rb, key), rtol=0, atol=1e-6, err_msg=f"{topic} {key}")


def test_every_log_of_the_table_is_there():
    names = set(generator().LOGS)
    assert names == {p.name for p in SAMPLES.iterdir() if p.name not in ("README.md", "generate.py")}
    readme = (SAMPLES / "README.md").read_text()
    for name in names:
        assert f"`{name}" in readme
    assert sum(p.stat().st_size for p in SAMPLES.rglob("*") if p.is_file()) < 20e6


@pytest.mark.parametrize("name", sorted(generator().LOGS))
def test_scenario_and_commands_reproduced(name):
    info = pipeline.info(SAMPLES / name)
    cfg, storage = generator().LOGS[name]
    assert info["storage"] == ("sqlite3" if storage == "sqlite3" else "mcap")
    assert info["format"] == ("mcap" if storage == "mcap-file" else "rosbag2")
    sc = info["scenario"]
    assert (sc["preset"], sc["controller"], sc["floor"], sc["seed"]) == (
        cfg.preset,
        cfg.controller,
        cfg.floor,
        cfg.seed,
    )
    # the 1 s lead-in, and the last /odom_rf2o, which arrives 150 ms after its scan's stamp
    assert cfg.duration_s + 1.0 <= info["duration_s"] <= cfg.duration_s + 1.0 + 0.16
    # a log with injected delays: the loop ran on true time, so its commands come back exactly once the
    # delays are undone (--time-offset TOPIC=DELAY: the sign convention of sync, end to end)
    from ddr_replay.logs import ReadOptions

    options = ReadOptions(time_offsets=cfg.delays)
    summary = pipeline.control(SAMPLES / name, options=options)
    assert summary["cmd_error"]["v_max"] < 1e-9 and summary["cmd_error"]["omega_max"] < 1e-9


CIRCLE_AND_FIGURE8 = sorted(generator().LOGS)


@pytest.mark.parametrize("name", CIRCLE_AND_FIGURE8)
def test_fused_estimate_beats_every_single_source(name):
    # every source drifts (scan-to-scan lidar odometry, wheel slip and scale, visual odometry scale):
    # fusing them must beat each one against the simulator's ground truth
    sources = pipeline.metrics(SAMPLES / name)["estimation"]["sources"]
    ape = {k: v["ape_translation_rmse"] for k, v in sources.items()}
    assert set(ape) >= {"wheel_odom", "lidar_odom", "visual_odom", "fused"}
    assert ape["fused"] < min(v for k, v in ape.items() if k != "fused")


def test_lidar_odometry_is_the_scan_to_scan_odometry_of_the_logs_scans(tmp_path):
    from typer.testing import CliRunner

    from cli.main import app
    from ddr_replay.logs import open_log
    from ddr_replay.logs.trajectory_files import read_tum

    log = SAMPLES / "create3_intelligent_rugged"
    out = tmp_path / "scan.tum"
    r = CliRunner().invoke(app, ["scan-odom", str(log), "--map-scans", "1", "-o", str(out)])
    assert r.exit_code == 0, r.output
    t_s, position, _q = read_tum(out)
    with open_log(log) as lg:
        rf2o = lg.read("/odom_rf2o")
    assert len(t_s) == len(rf2o) > 500  # 76 s of scans at 7.7 Hz
    np.testing.assert_allclose(t_s, rf2o.t_ns / 1e9, rtol=0, atol=1e-6)
    np.testing.assert_allclose(position[:, :2], rf2o.position[:, :2], rtol=0, atol=1e-6)


def test_table_one_on_the_rugged_pair():
    # the paper's claim on the sample pair: the intelligent controller beats FBL on all five rows
    table = pipeline.table([SAMPLES / "create3_fbl_rugged"], [SAMPLES / "create3_intelligent_rugged"])
    rows = {r["metric"]: r for r in table["rows"]}
    assert set(rows) == {"E_x", "E_y", "E_theta", "E_v", "E_omega"}
    for name, row in rows.items():
        assert row["candidate"] < row["baseline"], name
