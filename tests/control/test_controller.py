"""The controller's properties from the method (docs/method.md sections 3-5)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ddr_replay.control import Circle, IntelligentController, Line, dynamics, fit_circle
from ddr_replay.control.controller import saturate
from ddr_replay.scenario.controller_config import PRESETS, controller_preset

CREATE3 = controller_preset("create3")


def test_kanayama_errors_vanish_on_the_reference():
    circle = Circle(0.0, 0.5, 0.5, 0.5, phase=-np.pi / 2)
    ctrl = IntelligentController(CREATE3, circle)
    for t in (0.0, 1.3, 7.7):
        r = circle.at(t)
        _ref, e_x, e_y, e_th, v_c = ctrl.outer(t, float(r.x), float(r.y), float(r.theta))
        assert abs(e_x) < 1e-12 and abs(e_y) < 1e-12 and abs(e_th) < 1e-12
        np.testing.assert_allclose(v_c, [0.25, 0.5], atol=1e-12)  # v_d = r |w|, omega_d = w


def test_circle_reference_geometry():
    c = Circle(1.0, -2.0, 0.5, -0.5, phase=0.3)
    t = np.linspace(0, 10, 50)
    r = c.at(t)
    np.testing.assert_allclose(np.hypot(r.x - 1.0, r.y + 2.0), 0.5)
    # theta is the direction of motion: compare with the numerical derivative
    dt = 1e-6
    r2 = c.at(t + dt)
    np.testing.assert_allclose(np.arctan2(r2.y - r.y, r2.x - r.x), r.theta, atol=1e-5)
    assert np.all(r.v == 0.25) and np.all(r.omega == -0.5)


def test_eta_zero_is_the_fbl_law_term_by_term():
    cfg = dataclasses.replace(CREATE3, eta_v=0.0, eta_omega=0.0, d=0.05)
    ctrl = IntelligentController(cfg, Line(0, 0, 0, 0.2))
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, v_r, vr_dot = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        out = ctrl.inner(v, v_r, vr_dot, 0.05)
        M = dynamics.mass_matrix(cfg.m, cfg.I_z, cfg.d)
        C = dynamics.coriolis_matrix(cfg.m, cfg.d, v[1])
        B_inv = np.linalg.inv(dynamics.input_matrix(cfg.R, cfg.L))
        Lam = np.diag([cfg.lambda_v, cfg.lambda_omega])
        expected = B_inv @ C @ v + B_inv @ M @ (vr_dot - Lam @ (v - v_r))
        np.testing.assert_allclose(out["tau"], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(out["d_hat"], [0.0, 0.0])
        np.testing.assert_allclose(out["accel"], vr_dot - Lam @ (v - v_r), atol=1e-12)
    assert not ctrl.net_v.weights.any() and not ctrl.net_omega.weights.any()


def test_weights_stay_zero_when_tracking_exactly():
    ctrl = IntelligentController(CREATE3, Line(0, 0, 0, 0.2))
    for _ in range(50):
        ctrl.inner(np.array([0.2, 0.1]), np.array([0.2, 0.1]), np.zeros(2), 0.05)
    assert not ctrl.net_v.weights.any() and not ctrl.net_omega.weights.any()


def test_measured_conversion_restarts_from_the_measured_velocity():
    circle = Circle(0.0, 0.5, 0.5, 0.5, phase=-np.pi / 2)
    ctrl = IntelligentController(dataclasses.replace(CREATE3, eta_v=0.0, eta_omega=0.0), circle)
    step = ctrl.step(0.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.05)
    # first tick: vr_dot = 0, so cmd = v + dt (-Lambda (v - v_c))
    expected = np.array([0.1, 0.2]) + 0.05 * (-(np.array([0.1, 0.2]) - step.v_c))
    np.testing.assert_allclose(step.cmd, expected, atol=1e-12)


@pytest.mark.parametrize("rbf_input", ["v", "v_tilde"])
def test_lyapunov_function_does_not_increase(rbf_input):
    """Plant M v' + C v + tau_d = B tau with a disturbance the network can represent
    (tau_d = -M d, d_i = w*_i . phi_i): V = |v~|^2 / 2 + sum |w~_i|^2 / (2 eta_i) never increases
    beyond integration error, and v~ converges."""
    cfg = dataclasses.replace(CREATE3, eta_v=5.0, eta_omega=5.0, lambda_v=2.0, lambda_omega=2.0, rbf_input=rbf_input)
    ctrl = IntelligentController(cfg, Line(0, 0, 0, 0.2))
    w_star_v = np.array([0.0, 0.02, 0.05, -0.04, 0.03, 0.0])
    w_star_w = np.array([0.01, 0.0, -0.03, 0.02, 0.0, 0.04])
    v_r = np.array([0.3, 0.4])
    v = np.array([0.0, 0.0])
    M = dynamics.mass_matrix(cfg.m, cfg.I_z, cfg.d)
    B = dynamics.input_matrix(cfg.R, cfg.L)
    dt = 1e-4
    V, dissipated = [], 0.0
    lam = np.array([cfg.lambda_v, cfg.lambda_omega])
    for _ in range(60000):
        s = v - v_r if rbf_input == "v_tilde" else v
        d = np.array([w_star_v @ ctrl.net_v.activations(s[0]), w_star_w @ ctrl.net_omega.activations(s[1])])
        w_tilde = np.sum((w_star_v - ctrl.net_v.weights) ** 2) / (2 * cfg.eta_v) + np.sum(
            (w_star_w - ctrl.net_omega.weights) ** 2
        ) / (2 * cfg.eta_omega)
        V.append(0.5 * np.sum((v - v_r) ** 2) + w_tilde)
        dissipated += dt * float(lam @ (v - v_r) ** 2)
        out = ctrl.inner(v, v_r, np.zeros(2), dt)
        tau_d = -M @ d
        v = v + dt * np.linalg.solve(M, B @ out["tau"] - tau_d)  # C = 0 for d = 0
    V = np.array(V)
    assert np.max(np.diff(V)) < 1e-9  # non-increasing up to Euler error
    # V' = -lambda v~^2: what V lost is what the velocity error dissipated (w~ need not vanish).
    assert V[0] - V[-1] == pytest.approx(dissipated, rel=2e-2)
    assert np.linalg.norm(v - v_r) < 0.05 * np.linalg.norm(v_r)  # v~ converges (from |v_r| at rest)


def test_saturation_keeps_wheels_in_range():
    v, w = saturate(0.46, 1.9, CREATE3)
    half = CREATE3.wheel_base / 2
    assert max(abs(v + w * half), abs(v - w * half)) <= CREATE3.max_speed + 1e-12
    assert w / v == pytest.approx(1.9 / 0.46)  # curvature kept
    assert saturate(-5.0, 0.0, CREATE3) == (-0.46, 0.0)


def test_presets_hold_the_papers_values():
    c, b = PRESETS["create3"], PRESETS["bumperbot"]
    assert (c.m, c.R, c.L, c.I_z, c.lambda_v, c.eta_v, c.max_speed) == (2.5, 0.035, 0.287, 0.5, 1.0, 0.8, 0.46)
    assert (c.reference.r, c.reference.omega) == (0.5, 0.5)
    assert (b.m, b.R, b.L, b.I_z, b.lambda_v, b.eta_v) == (0.10054, 0.034, 0.17, 0.003, 3.0, 10.0)
    assert (b.reference.r, b.reference.omega) == (1.0, 0.4)
    assert (c.k1, c.k2, c.k3) == (b.k1, b.k2, b.k3) == (0.5, 1.0, 1.5)
    np.testing.assert_array_equal(c.centres_v, [-1.0, -0.5, -0.25, 0.25, 0.5, 1.0])
    np.testing.assert_array_equal(c.widths_v, [0.3, 0.2, 0.1, 0.1, 0.2, 0.3])


def test_fit_circle_recovers_the_reference():
    truth = Circle(0.3, -0.2, 0.5, -0.45, phase=1.0)
    t = np.linspace(0, 20, 400)
    r = truth.at(t)
    rng = np.random.default_rng(2)
    fitted = fit_circle(t, r.x + rng.normal(0, 0.005, t.size), r.y + rng.normal(0, 0.005, t.size))
    assert fitted.cx == pytest.approx(0.3, abs=0.003) and fitted.cy == pytest.approx(-0.2, abs=0.003)
    assert fitted.r == pytest.approx(0.5, abs=0.003) and fitted.omega == pytest.approx(-0.45, abs=1e-3)
    assert fitted.phase == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"rbf_input": "v_tilde"},
        {"vr_dot": "feedforward"},
        {"conversion": "integrate"},
        {"d": 0.05, "conversion": "integrate", "rbf_input": "v_tilde"},
    ],
)
def test_open_loop_is_step_tick_by_tick_bit_for_bit(options):
    """The re-simulation runs every tick at once; the closed-loop simulator steps. Both must give the
    same numbers, so that a simulated log is reproduced exactly (including a zero and a long dt)."""
    rng = np.random.default_rng(1)
    n = 2000
    t = np.arange(n) * 0.05
    dt = np.full(n, 0.05)
    dt[100], dt[200] = 0.0, 0.11
    x, y = 0.5 * np.cos(0.5 * t) + rng.normal(0, 0.02, n), 0.5 * np.sin(0.5 * t) + rng.normal(0, 0.02, n)
    th = 0.5 * t + np.pi / 2 + rng.normal(0, 0.05, n)
    v, w = 0.25 + rng.normal(0, 0.05, n), 0.5 + rng.normal(0, 1.0, n)
    cfg = dataclasses.replace(CREATE3, **options)
    ref = Circle(0.0, 0.0, 0.5, 0.5)
    stepped, batched = IntelligentController(cfg, ref), IntelligentController(cfg, ref)
    steps = [stepped.step(t[i], x[i], y[i], th[i], v[i], w[i], dt[i]) for i in range(n)]
    out = batched.open_loop(t, dt, x, y, th, v, w)
    for name in ("cmd", "cmd_raw", "d_hat", "w_v", "w_omega", "phi_v", "tau", "accel", "vr_dot", "v_c"):
        np.testing.assert_array_equal(out[name], np.array([getattr(s, name) for s in steps]), err_msg=name)
    np.testing.assert_array_equal(out["errors"], [[s.e_x, s.e_y, s.e_theta] for s in steps])
    assert (out["cmd"] != out["cmd_raw"]).any()  # the saturation was exercised
    np.testing.assert_array_equal(batched.net_v.weights, stepped.net_v.weights)
