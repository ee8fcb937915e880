"""The notebooks: stored executed, with their figures, as the script writes them; executed afresh here,
their key numbers (each notebook's ``facts``) checked against what the paper and the sample logs say."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
MAX_BYTES = 300_000


def script():
    spec = importlib.util.spec_from_file_location("make_notebooks", NOTEBOOKS / "make_notebooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check_table1(facts: dict) -> None:
    rows = ("E_x", "E_y", "E_theta", "E_v", "E_omega")
    for floor in ("smooth", "rugged", "soft"):
        for row in rows:  # steady-state errors of a robot that tracks: centimetres, hundredths of a radian
            assert 0 < facts[floor][row]["candidate"] < 0.25 and 0 < facts[floor][row]["baseline"] < 0.25
    for floor in ("rugged", "soft"):  # the paper's claim: better on every row where the floor disturbs
        assert all(facts[floor][row]["candidate"] < facts[floor][row]["baseline"] for row in rows)
    rugged = facts["rugged"]["E_theta"]
    assert rugged["candidate"] < 0.85 * rugged["baseline"]  # the heading error down by more than 15 %


def check_sensor_failure(facts: dict) -> None:
    assert 200 < facts["vo_lost"] < 240  # 15 s of visual odometry at 15 Hz
    assert facts["ape_baseline"] < 0.1 and facts["ape_failed"] < 0.1  # metres
    # differential visual odometry: losing it for 15 s costs the estimate (and the tracking) little
    assert abs(facts["ape_failed"] - facts["ape_baseline"]) < 0.01
    assert (
        facts["E_x_failed"] < 1.2 * facts["E_x_baseline"] and facts["E_theta_failed"] < 1.2 * facts["E_theta_baseline"]
    )


def check_learning_rate(facts: dict) -> None:
    open_loop, closed = facts["open_loop"], facts["closed_loop"]
    assert open_loop["0.8"]["v_max"] < 1e-9  # eta 0.8 is the logged controller: its commands, exactly
    assert all(row["v_rmse"] > 1e-4 for eta, row in open_loop.items() if eta != "0.8")  # other rates differ
    assert closed["0.8"]["E_theta"] < closed["0.0"]["E_theta"] and closed["0.4"]["E_theta"] < closed["0.0"]["E_theta"]


CHECKS = {
    "table1.ipynb": check_table1,
    "sensor_failure.ipynb": check_sensor_failure,
    "learning_rate.ipynb": check_learning_rate,
}


def test_every_notebook_is_checked():
    assert set(NAMES) == set(CHECKS) == set(script().NOTEBOOKS)


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stored_with_its_outputs(name):
    """Readable without running: every code cell ran, without errors, and the figures are PNGs."""
    nbformat = pytest.importorskip("nbformat")
    assert (NOTEBOOKS / name).stat().st_size < MAX_BYTES
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    code = [cell for cell in nb.cells if cell.cell_type == "code"]
    assert all(cell.execution_count for cell in code)
    outputs = [out for cell in code for out in cell.outputs]
    assert not [out for out in outputs if out.output_type == "error"]
    assert not [out for out in outputs if out.output_type == "stream" and out.name == "stderr"]
    assert any("image/png" in out.get("data", {}) for out in outputs)
    if name == "table1.ipynb":  # Table I rendered as a table
        assert sum("| E_theta (rad)" in out.get("data", {}).get("text/markdown", "") for out in outputs) == 3


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_and_its_numbers_hold(name):
    nbformat = pytest.importorskip("nbformat")
    pytest.importorskip("nbclient")
    module = script()
    nb = module.build(name)  # the stored cells (the next test checks), without their outputs
    nb.cells.append(nbformat.v4.new_code_cell("import json\nprint(json.dumps(facts))"))
    module.execute(nb)
    outputs = [out for cell in nb.cells if cell.cell_type == "code" for out in cell.outputs]
    assert not [out for out in outputs if out.output_type == "error"]
    CHECKS[name](json.loads(nb.cells[-1].outputs[-1]["text"]))


def test_notebooks_are_what_the_script_writes():
    nbformat = pytest.importorskip("nbformat")
    module = script()
    for name in module.NOTEBOOKS:
        stored = nbformat.read(NOTEBOOKS / name, as_version=4)
        built = module.build(name)
        assert [(c.cell_type, c.source, c.id) for c in stored.cells] == [
            (c.cell_type, c.source, c.id) for c in built.cells
        ]
