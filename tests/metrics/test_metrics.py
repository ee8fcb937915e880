"""Metrics against closed-form cases, the window rules, Table I and gates."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay.control import Circle
from ddr_replay.errors import UsageError
from ddr_replay.metrics.estimation import Trajectory, estimation_errors
from ddr_replay.metrics.gates import parse_gate
from ddr_replay.metrics.table import build_table, render
from ddr_replay.metrics.tracking import tracking_metrics
from ddr_replay.metrics.windows import steady_state_window

CIRCLE = Circle(0.0, 0.5, 0.5, 0.5, phase=-np.pi / 2)
T = np.arange(0, 4 * np.pi / 0.5, 0.01)  # two revolutions


def ref_arrays(t):
    r = CIRCLE.at(t)
    return np.column_stack([r.x, r.y, r.theta])


def test_constant_offset_gives_that_constant():
    ref = ref_arrays(T)
    state = ref - np.array([0.03, -0.02, 0.05])
    w = steady_state_window(T, omega=0.5)
    m = tracking_metrics(T, state, ref, np.zeros((T.size, 2)) + np.array([0.01, -0.02]), w)
    assert m["E_x"].rmse == pytest.approx(0.03) and m["E_x"].mean == pytest.approx(0.03) and m["E_x"].std < 1e-12
    assert m["E_y"].rmse == pytest.approx(0.02) and m["E_y"].mean == pytest.approx(-0.02)
    assert m["E_theta"].rmse == pytest.approx(0.05)
    assert m["E_v"].rmse == pytest.approx(0.01) and m["E_omega"].rmse == pytest.approx(0.02)


def test_pure_time_lag_gives_the_chord():
    # A robot exactly on the circle but tau seconds late: its position error is the chord 2 r sin(w tau / 2)
    # (along-track r sin(w tau), cross-track r (1 - cos(w tau))), its heading error w tau.
    tau, r, w = 0.4, 0.5, 0.5
    ref = ref_arrays(T)
    state = ref_arrays(T - tau)
    window = steady_state_window(T, omega=w)
    m = tracking_metrics(T, state, ref, np.zeros((T.size, 2)), window)
    chord = 2 * r * np.sin(w * tau / 2)
    # over whole revolutions x and y errors share the chord equally
    assert np.hypot(m["E_x"].rmse, m["E_y"].rmse) == pytest.approx(chord, rel=1e-3)
    assert m["E_theta"].rmse == pytest.approx(w * tau, rel=1e-9)
    assert m["along_track"].rmse == pytest.approx(r * np.sin(w * tau), rel=1e-9)
    assert m["cross_track"].rmse == pytest.approx(r * (1 - np.cos(w * tau)), rel=1e-6)


def test_window_rules_select_the_documented_samples():
    t = np.arange(0, 40.0001, 0.05)
    w = steady_state_window(t, omega=0.5)
    assert w.start_s == pytest.approx(2 * np.pi / 0.5) and w.end_s == 40.0 and "1 revolution" in w.rule
    sel = t[w.mask(t)]
    assert sel[0] >= 2 * np.pi / 0.5 and sel[0] - 0.05 < 2 * np.pi / 0.5
    assert steady_state_window(t, omega=0.5, laps=2).start_s == pytest.approx(4 * np.pi / 0.5)
    e = steady_state_window(t, start_s=5.0, end_s=20.0)
    assert (e.start_s, e.end_s, e.rule) == (5.0, 20.0, "explicit")
    assert np.count_nonzero(e.mask(t)) == 301  # 5.00, 5.05, ..., 20.00
    # automatic: an error decaying to a noise floor settles where it last leaves the band
    rng = np.random.default_rng(0)
    err = 0.5 * np.exp(-t / 2.0) + rng.uniform(0, 0.002, t.size)
    auto = steady_state_window(t, auto_error=err, rule="auto")
    band = 1.5 * np.percentile(err[t >= 20], 95)
    assert np.all(err[t >= auto.start_s] <= band)
    assert err[np.flatnonzero(t < auto.start_s)[-1]] > band
    with pytest.raises(UsageError, match="empty"):
        steady_state_window(t, omega=0.01)


def test_evo_ape_translation():
    t = np.arange(0, 10, 0.1)
    gt = Trajectory((t * 1e9).astype(np.int64), np.cos(t), np.sin(t), t + np.pi / 2)
    # a rigidly moved copy: zero error after se2 alignment, the offset without
    a, dx, dy = 0.3, 1.0, -2.0
    x = np.cos(a) * gt.x - np.sin(a) * gt.y + dx
    y = np.sin(a) * gt.x + np.cos(a) * gt.y + dy
    est = Trajectory(gt.t_ns.copy(), x, y, gt.yaw + a)
    assert estimation_errors(est, gt, alignment="se2")["ape_translation_rmse"] < 1e-9
    assert estimation_errors(est, gt, alignment="origin")["ape_translation_rmse"] < 1e-9
    plain = estimation_errors(est, gt)
    expected = np.sqrt(np.mean((x - gt.x) ** 2 + (y - gt.y) ** 2))
    assert plain["ape_translation_rmse"] == pytest.approx(expected)
    assert plain["yaw"]["rmse"] == pytest.approx(a)


def test_se2_alignment_says_it_projected():
    # ground truth that climbs, an estimate in the plane moved rigidly in it: se2 drops z before
    # aligning (zero error), and says so; the plain comparison is 3-D and counts the height
    t = np.arange(0, 10, 0.1)
    z = 0.5 * np.sin(t)
    gt = Trajectory((t * 1e9).astype(np.int64), np.cos(t), np.sin(t), t + np.pi / 2, None, None, z)
    est = Trajectory(gt.t_ns.copy(), gt.x + 1.0, gt.y - 2.0, gt.yaw, None, None, np.zeros_like(t))
    se2 = estimation_errors(est, gt, alignment="se2")
    assert se2["ape_translation_rmse"] < 1e-9 and se2["dimension"] == "projected to the xy plane"
    plain = estimation_errors(est, gt)
    assert plain["dimension"] == "3-D"
    assert plain["ape_translation_rmse"] == pytest.approx(np.sqrt(np.mean(1.0 + 4.0 + z**2)))


def test_association_interpolates_or_takes_the_nearest():
    tg = np.arange(0, 10, 0.1)
    gt = Trajectory((tg * 1e9).astype(np.int64), tg, 0 * tg, 0 * tg, np.ones_like(tg), 0 * tg)
    te = np.arange(0.05, 9.9, 0.2)  # half-way between ground-truth samples
    est = Trajectory((te * 1e9).astype(np.int64), te, 0 * te, 0 * te, np.ones_like(te), 0 * te)
    assert estimation_errors(est, gt)["position"]["max"] < 1e-9  # interpolated: exact
    near = estimation_errors(est, gt, association="nearest", tolerance_s=0.06)
    assert near["position"]["max"] == pytest.approx(0.05, abs=1e-6) and near["associated"] == te.size
    assert estimation_errors(est, gt, association="nearest", tolerance_s=0.01)["associated"] == 0


WINDOW = {"start_s": 10.0, "end_s": 60.0, "rule": "explicit"}


def test_table_layout_and_change():
    base = [{"E_x": 0.0712, "E_y": 0.0416, "E_theta": 0.1242, "E_v": 0.0416, "E_omega": 0.055, "window": WINDOW}]
    cand = [{"E_x": 0.0138, "E_y": 0.0315, "E_theta": 0.0218, "E_v": 0.0192, "E_omega": 0.0391, "window": WINDOW}]
    table = build_table(base, cand)
    change = {r["metric"]: r["change_pct"] for r in table["rows"]}
    # the paper's own Table I numbers
    assert change["E_x"] == pytest.approx(80.62, abs=0.05) and change["E_theta"] == pytest.approx(82.45, abs=0.05)
    assert change["E_v"] == pytest.approx(53.85, abs=0.05) and change["E_omega"] == pytest.approx(28.91, abs=0.05)
    md = render(table, "markdown")
    assert md.splitlines()[0].startswith("| Metric") and "E_theta (rad)" in md
    assert render(table, "csv").splitlines()[0] == "metric,baseline,candidate,change_pct"
    assert "\\begin{tabular}" in render(table, "latex")
    # what the numbers assume is said beside them, not only in the JSON
    said = "steady-state window: [10.000, 60.000] s after the controller start (explicit)"
    assert md.splitlines()[-1] == said and render(table, "latex").splitlines()[-1] == f"% {said}"
    assert json.loads(render(table, "json"))["rows"][0]["metric"] == "E_x"
    two = build_table(base * 2, [*cand, {**cand[0], "E_x": 0.0238}])
    assert two["rows"][0]["candidate"] == pytest.approx(0.0188) and two["rows"][0]["candidate_std"] == pytest.approx(
        0.005
    )


def test_gates():
    g = parse_gate("E_x>0.05")
    assert g.failed({"E_x": 0.06}) == "E_x = 0.06 > 0.05" and g.failed({"E_x": 0.04}) is None
    with pytest.raises(UsageError, match="METRIC OP NUMBER"):
        parse_gate("E_x is big")
    with pytest.raises(UsageError, match="no metric E_z"):
        parse_gate("E_z<1").failed({"E_x": 1.0})


runner = CliRunner()


def test_paper_table_on_the_bundled_rugged_pair():
    """The paper's qualitative result: the intelligent controller beats FBL on every Table I row."""
    result = runner.invoke(
        app, ["table", "sample_logs/create3_fbl_rugged", "sample_logs/create3_intelligent_rugged", "--format", "json"]
    )
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert [r["metric"] for r in data["rows"]] == ["E_x", "E_y", "E_theta", "E_v", "E_omega"]
    for row in data["rows"]:
        assert row["candidate"] < row["baseline"] and row["change_pct"] > 0
    assert data["window"]["start_s"] == pytest.approx(2 * np.pi / 0.5)


def test_metrics_json_and_gate_exit_codes():
    result = runner.invoke(app, ["metrics", "sample_logs/create3_intelligent_vo_failure", "--json"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    for key in ("E_x", "E_y", "E_theta", "E_v", "E_omega"):
        assert isinstance(data[key], float)
    assert set(data["window"]) >= {"start_s", "end_s"} and data["state"].startswith("fused")
    sources = data["estimation"]["sources"]
    assert set(sources) == {"wheel_odom", "lidar_odom", "visual_odom", "fused"}
    # VO re-initialised 0.35 m / 0.25 m away: its APE is the largest; the EKF stayed with the truth
    assert sources["visual_odom"]["ape_translation_rmse"] > 0.2 > 0.1 > sources["fused"]["ape_translation_rmse"]
    failed = runner.invoke(app, ["metrics", "sample_logs/create3_intelligent_vo_failure", "--fail-if", "E_x>0.0001"])
    assert failed.exit_code == 1 and "gate failed: E_x" in failed.stderr
    ok = runner.invoke(app, ["-q", "metrics", "sample_logs/create3_intelligent_vo_failure", "--fail-if", "E_x>10"])
    assert ok.exit_code == 0
    # a bound that is not a number is refused before any work: nothing measured, nothing printed
    for args in (
        ["metrics", "sample_logs/create3_intelligent_vo_failure"],
        ["table", "sample_logs/create3_fbl_rugged", "sample_logs/create3_intelligent_rugged"],
    ):
        bad = runner.invoke(app, [*args, "--fail-if", "E_x>nan"])
        assert bad.exit_code == 2 and "--fail-if 'E_x>nan'" in bad.stderr and bad.stdout == ""
