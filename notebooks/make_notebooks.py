"""Write the notebooks (without outputs) from the cells below: ``python notebooks/make_notebooks.py``.

The notebooks call the library, not the command line; the test suite executes every one of them.
"""

from __future__ import annotations

from pathlib import Path

import nbformat

HERE = Path(__file__).parent
SAMPLES = 'SAMPLES = Path("..") / "sample_logs"  # the notebooks run from notebooks/'


def setup(*imports: str, then: str = "") -> str:
    """The first code cell: imports first, then the sample logs' folder."""
    lines = ["from pathlib import Path", "", "from ddr_replay import pipeline", *imports, "", SAMPLES]
    return "\n".join(lines) + (f"\n{then}" if then else "")


NOTEBOOKS = {
    "table1.ipynb": [
        ("markdown", "# The paper's Table I, regenerated from the sample logs\n\n"
                     "FBL (the baseline, eta = 0) against the intelligent controller (eta = 0.8) on each floor. "
                     "Each log is a closed-loop run of `ddr-replay simulate`; the metrics are taken on the fused "
                     "estimate, over the default steady-state window (one revolution dropped), as the paper does."),
        ("code", setup("from ddr_replay.metrics.table import render")),
        ("code", """tables = {}
for floor in ("smooth", "rugged", "soft"):
    suffix = ".mcap" if floor == "soft" else ""
    tables[floor] = pipeline.table([SAMPLES / f"create3_fbl_{floor}{suffix}"],
                                   [SAMPLES / f"create3_intelligent_{floor}{suffix}"])
    print(f"## {floor} floor")
    print(render(tables[floor], "markdown"))"""),
        ("markdown", "The paper reports the rugged floor: the intelligent controller is better on every row."),
        ("code", """rugged = {row["metric"]: row for row in tables["rugged"]["rows"]}
assert all(row["candidate"] < row["baseline"] for row in rugged.values())
{name: round(row["change_pct"], 1) for name, row in rugged.items()}"""),
    ],
    "sensor_failure.ipynb": [
        ("markdown", "# What if visual odometry fails?\n\n"
                     "Drop the visual odometry of a run for 15 s (`vo:drop`) and compare the fused estimate with "
                     "ground truth and the tracking metrics on it, with and without the failure. The paper's "
                     "configuration fuses visual odometry as differential data, so losing it costs little."),
        ("code", setup("from ddr_replay.estimation import run_ekf",
                       "from ddr_replay.estimation.faults import parse_fault", "from ddr_replay.logs import open_log",
                       "from ddr_replay.scenario.presets import load_preset",
                       then='LOG = SAMPLES / "create3_intelligent_rugged"')),
        ("code", """def replay(faults):
    with open_log(LOG) as log:
        roles = pipeline.log_roles(log)
        run = run_ekf(log, load_preset("paper"), roles=roles, faults=[parse_fault(f) for f in faults])
        control = pipeline.resimulate_log(log, roles, run.states(), run)
        tracking = pipeline.tracking_of(control)
        estimation = pipeline.estimation_of(log, roles, run)
    return run, tracking, estimation

baseline = replay([])
failed = replay(["vo:drop:20-35"])
for name, (run, tracking, estimation) in {"all sensors": baseline, "VO lost 20-35 s": failed}.items():
    vo = run.sensor_stats()["vo"]
    print(f"{name:16s} VO used {vo['used']:5d}  fused APE {estimation['sources']['fused']['ape_translation_rmse']:.4f} m"
          f"  E_x {tracking['E_x']:.4f}  E_theta {tracking['E_theta']:.4f}")"""),
        ("code", """lost = baseline[0].sensor_stats()["vo"]["used"] - failed[0].sensor_stats()["vo"]["used"]
assert 200 < lost < 240  # 15 s of visual odometry at 15 Hz
assert failed[2]["sources"]["fused"]["ape_translation_rmse"] < 0.1"""),
    ],
    "learning_rate.ipynb": [
        ("markdown", "# Tuning the learning rate\n\n"
                     "Open-loop: re-simulate the controller of a logged run with other learning rates and see what "
                     "it would have commanded. Closed-loop: simulate the run again with each rate and measure the "
                     "tracking error it actually gets."),
        ("code", "import tempfile\n" + setup(then='LOG = SAMPLES / "create3_intelligent_rugged"')),
        ("code", """summary = pipeline.control(LOG, etas=[0.0, 0.2, 0.4, 0.8, 1.6])
for row in summary["sweep"]:
    print(f"eta {row['eta']:4.1f}: command differs from the logged one by v RMSE {row['cmd_error']['v_rmse']:.4f} m/s; "
          f"v~ RMS {row['v_tilde_rms'][0]:.4f} m/s")"""),
        ("code", """results = {}
with tempfile.TemporaryDirectory() as tmp:
    for eta in (0.0, 0.4, 0.8):
        path = Path(tmp) / f"eta_{eta}"
        pipeline.simulate(path, controller="fbl" if eta == 0 else "intelligent", eta=None if eta == 0 else eta,
                          floor="rugged", duration_s=40.0, seed=12)
        results[eta] = pipeline.metrics(path)
for eta, m in results.items():
    print(f"eta {eta:3.1f}: E_x {m['E_x']:.4f}  E_theta {m['E_theta']:.4f}  E_v {m['E_v']:.4f}")"""),
        ("code", """assert results[0.8]["E_theta"] < results[0.0]["E_theta"]
assert summary["sweep"][3]["cmd_error"]["v_max"] < 1e-9  # eta 0.8 is the logged controller"""),
    ],
}


def main() -> None:
    for name, cells in NOTEBOOKS.items():
        nb = nbformat.v4.new_notebook()
        nb.cells = [nbformat.v4.new_markdown_cell(src) if kind == "markdown" else nbformat.v4.new_code_cell(src)
                    for kind, src in cells]
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        for i, cell in enumerate(nb.cells):
            cell["id"] = f"cell-{i}"  # stable ids: regenerating changes nothing
        nbformat.write(nb, HERE / name)
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
