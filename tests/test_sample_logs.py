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
    assert info["duration_s"] == pytest.approx(cfg.duration_s + 1.0, abs=0.1)
    # a log with injected delays: the loop ran on true time, so its commands come back exactly once the
    # delays are undone (--time-offset TOPIC=DELAY: the sign convention of sync, end to end)
    from ddr_replay.logs import ReadOptions

    options = ReadOptions(time_offsets=cfg.delays)
    summary = pipeline.control(SAMPLES / name, options=options)
    assert summary["cmd_error"]["v_max"] < 1e-9 and summary["cmd_error"]["omega_max"] < 1e-9
