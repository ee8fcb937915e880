"""The bundled sample logs: regenerated bit for bit, holding what their README says, and replayed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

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
    (written,) = generator().generate(tmp_path, [name])
    assert tree(written) == tree(SAMPLES / name)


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
    assert (sc["preset"], sc["controller"], sc["floor"], sc["seed"]) == (cfg.preset, cfg.controller, cfg.floor, cfg.seed)
    assert info["duration_s"] == pytest.approx(cfg.duration_s + 1.0, abs=0.1)
    summary = pipeline.control(SAMPLES / name)
    assert summary["cmd_error"]["v_max"] < 1e-9 and summary["cmd_error"]["omega_max"] < 1e-9
