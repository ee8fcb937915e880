"""Write the notebooks from the cells below, executed, with their outputs and figures:
``python notebooks/make_notebooks.py`` (about a minute; ``--no-execute`` writes them without outputs).

The notebooks call the library, not the command line, so that a reader sees what each step computes.
Each one ends its work in a ``facts`` dict of its key numbers; ``tests/test_notebooks.py`` executes
every notebook afresh and checks those numbers against what the paper and the sample logs' design say.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).parent
SAMPLES = 'SAMPLES = Path("..") / "sample_logs"  # the notebooks run from notebooks/'
# Figures as PNG at a modest resolution: each notebook stays well under 300 KB with its outputs.
PLOTS = (
    "%matplotlib inline\n%config InlineBackend.figure_formats = ['png']\n"
    "import matplotlib.pyplot as plt\n\nplt.rcParams.update({'figure.dpi': 72, 'figure.figsize': (10, 4)})"
)


def setup(*imports: str, then: str = "") -> str:
    """The first code cell: the plotting set-up, imports, then the sample logs' folder."""
    lines = [
        PLOTS,
        "from pathlib import Path",
        "",
        "import numpy as np",
        "",
        "from ddr_replay import pipeline",
        *imports,
        "",
        SAMPLES,
    ]
    return "\n".join(lines) + (f"\n{then}" if then else "")


NOTEBOOKS = {
    "table1.ipynb": [
        (
            "markdown",
            "# The paper's Table I, regenerated from the sample logs\n\n"
            "FBL (the baseline, eta = 0) against the intelligent controller (eta = 0.8) on each floor. "
            "Each log is a closed-loop run of `ddr-replay simulate`; the metrics are taken on the fused "
            "estimate, over the default steady-state window (one revolution dropped), as the paper does.",
        ),
        (
            "code",
            setup("from IPython.display import Markdown, display", "", "from ddr_replay.metrics.table import render"),
        ),
        (
            "code",
            """tables = {}
for floor in ("smooth", "rugged", "soft"):
    suffix = ".mcap" if floor == "soft" else ""
    tables[floor] = pipeline.table([SAMPLES / f"create3_fbl_{floor}{suffix}"],
                                   [SAMPLES / f"create3_intelligent_{floor}{suffix}"])
    display(Markdown(f"### {floor} floor\\n\\n" + render(tables[floor], "markdown")))""",
        ),
        ("markdown", "The paper reports the rugged floor: the intelligent controller is better on every row."),
        (
            "code",
            """rugged = {row["metric"]: row for row in tables["rugged"]["rows"]}
assert all(row["candidate"] < row["baseline"] for row in rugged.values())
facts = {floor: {row["metric"]: {"baseline": row["baseline"], "candidate": row["candidate"]} for row in t["rows"]}
         for floor, t in tables.items()}
{name: round(row["change_pct"], 1) for name, row in rugged.items()}""",
        ),
        (
            "markdown",
            "## The runs against their reference\n\n"
            "The rugged floor's two runs: the fused estimate (what the controller saw) against the "
            "reference circle, and the distance between them over time.",
        ),
        (
            "code",
            """fig, (path_ax, err_ax) = plt.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
for label, name in (("FBL", "create3_fbl_rugged"), ("Intelligent", "create3_intelligent_rugged")):
    trace = pipeline.control_trace(SAMPLES / name).trace
    path_ax.plot(trace.state[:, 0], trace.state[:, 1], lw=1, label=label)
    err_ax.plot(trace.t_s, np.hypot(*(trace.reference[:, :2] - trace.state[:, :2]).T), lw=1, label=label)
path_ax.plot(trace.reference[:, 0], trace.reference[:, 1], "k--", lw=1, label="reference")
path_ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title="path (rugged floor)")
err_ax.set(xlabel="t since the controller start (s)", ylabel="distance to the reference (m)", title="position error")
path_ax.legend(loc="upper right", fontsize="small")
err_ax.legend()
fig.tight_layout()
plt.show()""",
        ),
    ],
    "sensor_failure.ipynb": [
        (
            "markdown",
            "# What if visual odometry fails?\n\n"
            "Drop the visual odometry of a run for 15 s (`vo:drop`) and compare the fused estimate with "
            "ground truth and the tracking metrics on it, with and without the failure. The paper's "
            "configuration fuses visual odometry as differential data, so losing it costs little.",
        ),
        (
            "code",
            setup(
                "from ddr_replay.pipeline.estimating import run_ekf",
                "from ddr_replay.estimation.faults import parse_fault",
                "from ddr_replay.logs import open_log",
                "from ddr_replay.scenario.presets import load_preset",
                then='LOG = SAMPLES / "create3_intelligent_rugged"',
            ),
        ),
        (
            "code",
            """def replay(faults):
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
          f"  E_x {tracking['E_x']:.4f}  E_theta {tracking['E_theta']:.4f}")""",  # noqa: E501 - the cell's own lines
        ),
        (
            "code",
            """lost = baseline[0].sensor_stats()["vo"]["used"] - failed[0].sensor_stats()["vo"]["used"]
assert 200 < lost < 240  # 15 s of visual odometry at 15 Hz
assert failed[2]["sources"]["fused"]["ape_translation_rmse"] < 0.1
facts = {"vo_lost": lost, **{f"{key}_{name}": value for name, (run, tracking, estimation) in
                             {"baseline": baseline, "failed": failed}.items()
                             for key, value in (("ape", estimation["sources"]["fused"]["ape_translation_rmse"]),
                                                ("E_x", tracking["E_x"]), ("E_theta", tracking["E_theta"]))}}
facts""",
        ),
        (
            "markdown",
            "## The estimate's error over time\n\n"
            "Distance of the fused estimate from ground truth, with the failure window shaded.",
        ),
        (
            "code",
            """with open_log(LOG) as log:
    start_ns = log.start_ns
    truth = log.read(pipeline.log_roles(log).get("ground_truth"))
fig, ax = plt.subplots()
for name, (run, _, _) in {"all sensors": baseline, "VO lost 20-35 s": failed}.items():
    states = run.states()
    gx = np.interp(states.t_ns, truth.t_ns, truth.position[:, 0])
    gy = np.interp(states.t_ns, truth.t_ns, truth.position[:, 1])
    ax.plot((states.t_ns - start_ns) / 1e9, np.hypot(states.x - gx, states.y - gy), lw=1, label=name)
ax.axvspan(20, 35, color="grey", alpha=0.2, label="no visual odometry")
ax.set(xlabel="t since the log start (s)", ylabel="|fused - ground truth| (m)", title="position error of the estimate")
ax.legend()
plt.show()""",
        ),
    ],
    "learning_rate.ipynb": [
        (
            "markdown",
            "# Tuning the learning rate\n\n"
            "Open-loop: re-simulate the controller of a logged run with other learning rates and see what "
            "it would have commanded. Closed-loop: simulate the run again with each rate and measure the "
            "tracking error it actually gets.",
        ),
        ("code", "import tempfile\n\n" + setup(then='LOG = SAMPLES / "create3_intelligent_rugged"')),
        (
            "code",
            """summary = pipeline.control(LOG, etas=[0.0, 0.2, 0.4, 0.8, 1.6])
for row in summary["sweep"]:
    print(f"eta {row['eta']:4.1f}: command differs from the logged one by v RMSE {row['cmd_error']['v_rmse']:.4f} m/s; "
          f"v~ RMS {row['v_tilde_rms'][0]:.4f} m/s")""",
        ),
        (
            "code",
            """results = {}
with tempfile.TemporaryDirectory() as tmp:
    for eta in (0.0, 0.4, 0.8):
        path = Path(tmp) / f"eta_{eta}"
        pipeline.simulate(path, controller="fbl" if eta == 0 else "intelligent", eta=None if eta == 0 else eta,
                          floor="rugged", duration_s=40.0, seed=12)
        results[eta] = pipeline.metrics(path)
for eta, m in results.items():
    print(f"eta {eta:3.1f}: E_x {m['E_x']:.4f}  E_theta {m['E_theta']:.4f}  E_v {m['E_v']:.4f}")""",
        ),
        (
            "code",
            """assert results[0.8]["E_theta"] < results[0.0]["E_theta"]
assert summary["sweep"][3]["cmd_error"]["v_max"] < 1e-9  # eta 0.8 is the logged controller
facts = {"open_loop": {row["eta"]: {"v_rmse": row["cmd_error"]["v_rmse"], "v_max": row["cmd_error"]["v_max"],
                                    "v_tilde_rms": row["v_tilde_rms"][0]} for row in summary["sweep"]},
         "closed_loop": {eta: {k: m[k] for k in ("E_x", "E_y", "E_theta", "E_v", "E_omega")} for eta, m in results.items()}}""",  # noqa: E501 - the cell's own lines
        ),
        (
            "markdown",
            "## What-if curves\n\n"
            "Left, open-loop: how far each rate's commands are from the logged ones (eta = 0.8 ran the "
            "robot, so its commands are the logged ones). Right, closed-loop: the steady-state tracking errors "
            "each rate gets.",
        ),
        (
            "code",
            """fig, (open_ax, closed_ax) = plt.subplots(1, 2)
etas = [row["eta"] for row in summary["sweep"]]
open_ax.plot(etas, [row["cmd_error"]["v_rmse"] for row in summary["sweep"]], "o-", label="v (m/s)")
open_ax.plot(etas, [row["cmd_error"]["omega_rmse"] for row in summary["sweep"]], "s-", label="omega (rad/s)")
open_ax.set(xlabel="eta", title="open loop: command RMSE against the logged one")
open_ax.legend()
closed_etas = list(results)
for key in ("E_x", "E_y", "E_theta"):
    closed_ax.plot(closed_etas, [results[eta][key] for eta in closed_etas], "o-", label=key)
closed_ax.set(xlabel="eta", title="closed loop: steady-state errors (m, rad)")
closed_ax.legend()
fig.tight_layout()
plt.show()""",
        ),
    ],
}


def build(name: str) -> nbformat.NotebookNode:
    """The notebook ``name`` from its cells, without outputs."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell(src) if kind == "markdown" else nbformat.v4.new_code_cell(src)
        for kind, src in NOTEBOOKS[name]
    ]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{i}"  # stable ids: regenerating changes only what the outputs change
    return nb


def execute(nb: nbformat.NotebookNode, timeout: int = 600) -> nbformat.NotebookNode:
    """Run every cell in a fresh kernel, from notebooks/ (the cells' paths are relative to it)."""
    import nbclient

    client = nbclient.NotebookClient(
        nb, timeout=timeout, kernel_name="python3", record_timing=False, resources={"metadata": {"path": str(HERE)}}
    )
    client.execute()
    return nb


def main(argv: list[str] | None = None) -> None:
    run = "--no-execute" not in (sys.argv[1:] if argv is None else argv)
    for name in NOTEBOOKS:
        nb = build(name)
        if run:
            execute(nb)
        nbformat.write(nb, HERE / name)
        print(f"wrote {HERE / name} ({(HERE / name).stat().st_size / 1024:.0f} KB)")


if __name__ == "__main__":
    main()
