"""The intelligent controller: Kanayama -> FBL inner law with an adaptive RBF disturbance estimate ->
velocity command (docs/method.md sections 3-5). One class for the closed-loop simulator, which calls
``step`` at each tick, and the open-loop re-simulation, which runs every tick at once
(``open_loop``).

At each tick with measured pose ``(x, y, theta)`` and body velocity ``v = (v_x, omega)``:

1. reference at ``t`` (seconds since the controller start): pose, ``v_d``, ``omega_d`` (and derivatives);
2. Kanayama: pose error of the controlled point ``(x + d cos theta, y + d sin theta)``, ``v_c``;
3. ``v_r := v_c``, ``v~ = v - v_r``, ``v_r'`` by backward difference (or the reference's derivative);
4. RBF: ``phi_i(s_i)`` with ``s_i = v_i`` (or ``v~_i``), ``d^_i = w_i . phi_i``;
5. ``tau = B^-1 C v + B^-1 M (v_r' - Lambda v~ - d^)``;
6. ``v' = M^-1 (B tau - C v)``; command ``v + dt v'`` (or the integrated command state), saturated;
7. weights adapt: ``w_i += dt eta_i v~_i phi_i``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddr_replay.control import dynamics, kanayama, rbf
from ddr_replay.control.rbf import RBFNetwork
from ddr_replay.scenario.controller_config import ControllerConfig


@dataclass(frozen=True)
class ControlStep:
    """Everything the controller computed at one tick."""

    t: float
    x_r: float
    y_r: float
    theta_r: float
    v_d: float
    omega_d: float
    e_x: float
    e_y: float
    e_theta: float
    v_c: np.ndarray  # (2,)
    vr_dot: np.ndarray  # (2,)
    v_tilde: np.ndarray  # (2,)
    phi_v: np.ndarray
    phi_omega: np.ndarray
    d_hat: np.ndarray  # (2,)
    w_v: np.ndarray  # weights used at this tick (before adapting)
    w_omega: np.ndarray
    tau: np.ndarray  # (2,) right, left
    accel: np.ndarray  # (2,) v'
    cmd_raw: np.ndarray  # (2,) before saturation
    cmd: np.ndarray  # (2,) v, omega sent to the robot


def saturate(v, omega, cfg: ControllerConfig):
    """|v| <= max_speed, |omega| <= max_yaw_rate, each wheel |v +- omega b / 2| <= max_speed (both
    wheels scaled together, keeping the curvature). Scalars or arrays."""
    scalar = np.ndim(v) == 0
    v = np.minimum(np.maximum(v, -cfg.max_speed), cfg.max_speed)
    omega = np.minimum(np.maximum(omega, -cfg.max_yaw_rate), cfg.max_yaw_rate)
    half = 0.5 * cfg.wheel_base
    fastest = np.maximum(np.abs(v + omega * half), np.abs(v - omega * half))
    k = cfg.max_speed / np.maximum(fastest, cfg.max_speed)  # exactly 1.0 within the limit
    v, omega = v * k, omega * k
    return (float(v), float(omega)) if scalar else (v, omega)


class IntelligentController:
    def __init__(self, cfg: ControllerConfig, reference) -> None:
        self.cfg = cfg
        self.reference = reference
        self.net_v = RBFNetwork(cfg.centres_v, cfg.widths_v, cfg.w0_v, cfg.eta_v)
        self.net_omega = RBFNetwork(cfg.centres_omega, cfg.widths_omega, cfg.w0_omega, cfg.eta_omega)
        self.M = dynamics.mass_matrix(cfg.m, cfg.I_z, cfg.d)
        self.M_inv = np.linalg.inv(self.M)
        self.B = dynamics.input_matrix(cfg.R, cfg.L)
        self.B_inv = dynamics.input_matrix_inverse(cfg.R, cfg.L)
        self.Lambda = np.diag([cfg.lambda_v, cfg.lambda_omega])
        self._prev_vr: np.ndarray | None = None
        self._cmd_state: np.ndarray | None = None

    def outer(self, t: float, x: float, y: float, theta: float) -> tuple:
        """Reference and Kanayama loop: (reference sample, e_x, e_y, e_theta, v_c)."""
        cfg = self.cfg
        ref = self.reference.at(t)
        xc, yc = x + cfg.d * np.cos(theta), y + cfg.d * np.sin(theta)
        e_x, e_y, e_th = kanayama.pose_error(xc, yc, theta, float(ref.x), float(ref.y), float(ref.theta))
        v_c = np.array(kanayama.velocity_command(e_x, e_y, e_th, float(ref.v), float(ref.omega), cfg.k1, cfg.k2, cfg.k3))
        return ref, e_x, e_y, e_th, v_c

    def _law(self, v0, v1, vt0, vt1, vrd0, vrd1, dh0, dh1) -> tuple:
        """tau = B^-1 C v + B^-1 M (v_r' - Lambda v~ - d^) and v' = M^-1 (B tau - C v), written out on
        the 2 x 2 matrices (the matrix products' arithmetic, equal up to rounding), for scalars or arrays."""
        cfg = self.cfg
        (m00, _), (_, m11) = self.M
        (b00, b01), (b10, b11) = self.B
        (i00, i01), (i10, i11) = self.B_inv
        (n00, n01), (n10, n11) = self.M_inv
        k = 2.0 * cfg.m * cfg.d * v1
        cv0, cv1 = -k * v1, k * v0  # C v
        a0 = vrd0 - cfg.lambda_v * vt0 - dh0
        a1 = vrd1 - cfg.lambda_omega * vt1 - dh1
        ma0, ma1 = m00 * a0, m11 * a1
        tau0 = (i00 * cv0 + i01 * cv1) + (i00 * ma0 + i01 * ma1)
        tau1 = (i10 * cv0 + i11 * cv1) + (i10 * ma0 + i11 * ma1)
        f0 = (b00 * tau0 + b01 * tau1) - cv0
        f1 = (b10 * tau0 + b11 * tau1) - cv1
        return tau0, tau1, n00 * f0 + n01 * f1, n10 * f0 + n11 * f1

    def inner(self, v: np.ndarray, v_r: np.ndarray, vr_dot: np.ndarray, dt: float) -> dict:
        """FBL + RBF on the velocity loop for reference ``v_r`` (the Kanayama output): torques, the
        model's acceleration, and the network's update (explicit Euler at ``dt``)."""
        cfg = self.cfg
        v_tilde = v - v_r
        s = v_tilde if cfg.rbf_input == "v_tilde" else v
        phi_v = self.net_v.activations(s[0])
        phi_w = self.net_omega.activations(s[1])
        w_v, w_w = self.net_v.weights.copy(), self.net_omega.weights.copy()
        d_hat = np.array([self.net_v.estimate(phi_v), self.net_omega.estimate(phi_w)])
        tau0, tau1, acc0, acc1 = self._law(float(v[0]), float(v[1]), float(v_tilde[0]), float(v_tilde[1]),
                                           float(vr_dot[0]), float(vr_dot[1]), float(d_hat[0]), float(d_hat[1]))
        tau, accel = np.array([tau0, tau1]), np.array([acc0, acc1])
        self.net_v.adapt(v_tilde[0], phi_v, dt)
        self.net_omega.adapt(v_tilde[1], phi_w, dt)
        return {"v_tilde": v_tilde, "phi_v": phi_v, "phi_omega": phi_w, "w_v": w_v, "w_omega": w_w,
                "d_hat": d_hat, "tau": tau, "accel": accel}

    def step(self, t: float, x: float, y: float, theta: float, v_x: float, omega: float, dt: float) -> ControlStep:
        cfg = self.cfg
        ref, e_x, e_y, e_th, v_c = self.outer(t, x, y, theta)
        v = np.array([v_x, omega])
        if cfg.vr_dot == "feedforward":
            vr_dot = np.array([float(ref.dv), float(ref.domega)])
        elif self._prev_vr is None or dt <= 0:
            vr_dot = np.zeros(2)
        else:
            vr_dot = (v_c - self._prev_vr) / dt
        self._prev_vr = v_c
        inner = self.inner(v, v_c, vr_dot, dt)
        accel = inner["accel"]
        if cfg.conversion == "integrate":
            if self._cmd_state is None:
                self._cmd_state = v.copy()
            cmd_raw = self._cmd_state + dt * accel
        else:
            cmd_raw = v + dt * accel
        cmd = np.array(saturate(cmd_raw[0], cmd_raw[1], cfg))
        if cfg.conversion == "integrate":
            self._cmd_state = cmd.copy()  # the command state cannot wind up past the limits
        return ControlStep(t, float(ref.x), float(ref.y), float(ref.theta), float(ref.v), float(ref.omega),
                           e_x, e_y, e_th, v_c, vr_dot, inner["v_tilde"], inner["phi_v"], inner["phi_omega"],
                           inner["d_hat"], inner["w_v"], inner["w_omega"], inner["tau"], accel, cmd_raw, cmd)

    def open_loop(self, t: np.ndarray, dt: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
                  v_x: np.ndarray, omega: np.ndarray) -> dict[str, np.ndarray]:
        """``step`` over every tick at once, for states that do not depend on the commands (the
        open-loop re-simulation): the same arithmetic, bit for bit, with the weights' Euler recursion
        as a running sum. Leaves the controller as ``step`` tick by tick would."""
        cfg = self.cfg
        n = t.shape[0]
        ref = self.reference.at(t)
        full = lambda a: np.broadcast_to(np.asarray(a, float), (n,))  # noqa: E731  (constant references)
        xr, yr, thr, vd, wd = (full(a) for a in (ref.x, ref.y, ref.theta, ref.v, ref.omega))
        xc, yc = x + cfg.d * np.cos(theta), y + cfg.d * np.sin(theta)
        e_x, e_y, e_th = kanayama.pose_error(xc, yc, theta, xr, yr, thr)
        vc0, vc1 = kanayama.velocity_command(e_x, e_y, e_th, vd, wd, cfg.k1, cfg.k2, cfg.k3)
        v_c = np.column_stack([vc0, vc1])
        if cfg.vr_dot == "feedforward":
            vr_dot = np.column_stack([full(ref.dv), full(ref.domega)])
        else:
            vr_dot = np.zeros((n, 2))
            prev = np.vstack([self._prev_vr if self._prev_vr is not None else v_c[:1], v_c[:-1]])
            ok = dt > 0
            if self._prev_vr is None:
                ok[0] = False
            vr_dot[ok] = (v_c[ok] - prev[ok]) / dt[ok, None]
        v = np.column_stack([v_x, omega])
        v_tilde = v - v_c
        s = v_tilde if cfg.rbf_input == "v_tilde" else v
        phi_v, phi_w = self.net_v.activations(s[:, 0]), self.net_omega.activations(s[:, 1])
        w_v = self._running_weights(self.net_v, v_tilde[:, 0], phi_v, dt)
        w_w = self._running_weights(self.net_omega, v_tilde[:, 1], phi_w, dt)
        d_hat = np.column_stack([rbf.dot(w_v, phi_v), rbf.dot(w_w, phi_w)])
        tau0, tau1, acc0, acc1 = self._law(v[:, 0], v[:, 1], v_tilde[:, 0], v_tilde[:, 1], vr_dot[:, 0],
                                           vr_dot[:, 1], d_hat[:, 0], d_hat[:, 1])
        accel = np.column_stack([acc0, acc1])
        if cfg.conversion == "integrate":  # the command state feeds back through the saturation
            cmd_raw, cmd = np.empty((n, 2)), np.empty((n, 2))
            state = self._cmd_state if self._cmd_state is not None else v[0].copy()
            for i in range(n):
                cmd_raw[i] = state + dt[i] * accel[i]
                cmd[i] = saturate(cmd_raw[i, 0], cmd_raw[i, 1], cfg)
                state = cmd[i]
            self._cmd_state = state.copy()
        else:
            cmd_raw = v + dt[:, None] * accel
            cmd = np.column_stack(saturate(cmd_raw[:, 0], cmd_raw[:, 1], cfg))
        self._prev_vr = v_c[-1].copy()
        return {"reference": np.column_stack([xr, yr, thr, vd, wd]), "errors": np.column_stack([e_x, e_y, e_th]),
                "v_c": v_c, "vr_dot": vr_dot, "v_tilde": v_tilde, "d_hat": d_hat, "tau": np.column_stack([tau0, tau1]),
                "accel": accel, "cmd_raw": cmd_raw, "cmd": cmd, "phi_v": phi_v, "phi_omega": phi_w,
                "w_v": w_v, "w_omega": w_w}

    @staticmethod
    def _running_weights(net: RBFNetwork, v_tilde: np.ndarray, phi: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """The weights used at each tick; the network ends with those after the last tick's update."""
        steps = (dt * net.eta * v_tilde)[:, None] * phi  # adapt's dt eta v~ phi, tick by tick
        w = np.cumsum(np.vstack([net.weights[None, :], steps]), axis=0)  # sequential sums, as adapt's
        net.weights = w[-1].copy()
        return w[:-1]
