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
from ddr_replay.control.references import Reference, ReferenceSample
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


def saturate(
    v: kanayama.Value, omega: kanayama.Value, cfg: ControllerConfig
) -> tuple[float, float] | tuple[np.ndarray, np.ndarray]:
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
    """The law is written once, over arrays of ticks (``open_loop``); ``step`` runs it on one tick.

    Steps 1-6 hold no state of their own except three recursions, carried between calls: the previous
    tick's ``v_c`` (the backward difference of step 3), the RBF weights (step 7: a running sum over the
    ticks) and, for ``conversion = "integrate"``, the command state (fed back through the saturation,
    so a loop over the ticks)."""

    def __init__(self, cfg: ControllerConfig, reference: Reference) -> None:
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

    # -- the law, over n ticks: every argument and result has the ticks on its first axis ----------

    def _outer(self, t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray) -> tuple:
        """Steps 1-2: the reference (n, 7: x, y, theta, v_d, omega_d, v_d', omega_d'), the errors
        (n, 3: e_x, e_y, e_theta) and ``v_c`` (n, 2)."""
        cfg = self.cfg
        ref = self.reference.at(t)
        reference = np.empty((t.shape[0], 7))
        for j, a in enumerate((ref.x, ref.y, ref.theta, ref.v, ref.omega, ref.dv, ref.domega)):
            reference[:, j] = a  # a constant (a scalar) fills its column
        xr, yr, thr, vd, wd = reference[:, :5].T
        xc, yc = x + cfg.d * np.cos(theta), y + cfg.d * np.sin(theta)
        errors = kanayama.pose_error(xc, yc, theta, xr, yr, thr)
        v_c = np.column_stack(kanayama.velocity_command(*errors, vd, wd, cfg.k1, cfg.k2, cfg.k3))
        return reference, np.column_stack(errors), v_c

    def _vr_dot(self, reference: np.ndarray, v_c: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """Step 3's ``v_r'``: the reference's derivative, or the backward difference of ``v_c`` (zero at
        the first tick and where ``dt <= 0``). Remembers the last ``v_c``."""
        if self.cfg.vr_dot == "feedforward":
            vr_dot = reference[:, 5:7].copy()
        else:
            vr_dot = np.zeros_like(v_c)
            prev = np.vstack([self._prev_vr if self._prev_vr is not None else v_c[:1], v_c[:-1]])
            ok = dt > 0
            if self._prev_vr is None:
                ok[0] = False
            vr_dot[ok] = (v_c[ok] - prev[ok]) / dt[ok, None]
        self._prev_vr = v_c[-1].copy()
        return vr_dot

    def _inner(self, v: np.ndarray, v_r: np.ndarray, vr_dot: np.ndarray, dt: np.ndarray) -> dict:
        """Steps 4-7: the RBF estimate, the torques and the model's acceleration; the weights adapt
        (explicit Euler at ``dt``) after each tick."""
        cfg = self.cfg
        v_tilde = v - v_r
        s = v_tilde if cfg.rbf_input == "v_tilde" else v
        phi_v, phi_w = self.net_v.activations(s[:, 0]), self.net_omega.activations(s[:, 1])
        w_v = self._running_weights(self.net_v, v_tilde[:, 0], phi_v, dt)
        w_w = self._running_weights(self.net_omega, v_tilde[:, 1], phi_w, dt)
        d_hat = np.column_stack([rbf.dot(w_v, phi_v), rbf.dot(w_w, phi_w)])
        tau0, tau1, acc0, acc1 = self._law(
            v[:, 0], v[:, 1], v_tilde[:, 0], v_tilde[:, 1], vr_dot[:, 0], vr_dot[:, 1], d_hat[:, 0], d_hat[:, 1]
        )
        return {
            "v_tilde": v_tilde,
            "phi_v": phi_v,
            "phi_omega": phi_w,
            "w_v": w_v,
            "w_omega": w_w,
            "d_hat": d_hat,
            "tau": np.column_stack([tau0, tau1]),
            "accel": np.column_stack([acc0, acc1]),
        }

    def _law(
        self,
        v0: np.ndarray,
        v1: np.ndarray,
        vt0: np.ndarray,
        vt1: np.ndarray,
        vrd0: np.ndarray,
        vrd1: np.ndarray,
        dh0: np.ndarray,
        dh1: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Steps 5-6: tau = B^-1 C v + B^-1 M (v_r' - Lambda v~ - d^) and v' = M^-1 (B tau - C v),
        written out on the 2 x 2 matrices (the matrix products' arithmetic, equal up to rounding)."""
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

    @staticmethod
    def _running_weights(net: RBFNetwork, v_tilde: np.ndarray, phi: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """The weights used at each tick; the network ends with those after the last tick's update."""
        steps = (dt * net.eta * v_tilde)[:, None] * phi  # adapt's dt eta v~ phi, tick by tick
        w = np.cumsum(np.vstack([net.weights[None, :], steps]), axis=0)  # sequential sums, as adapt's
        net.weights = w[-1].copy()
        return w[:-1]

    def _command(self, v: np.ndarray, accel: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step 6's command before and after the saturation: ``v + dt v'``, or the command state
        integrated (it feeds back through the saturation, so it cannot wind up past the limits)."""
        cfg = self.cfg
        if cfg.conversion != "integrate":
            cmd_raw = v + dt[:, None] * accel
            return cmd_raw, np.column_stack(saturate(cmd_raw[:, 0], cmd_raw[:, 1], cfg))
        cmd_raw, cmd = np.empty_like(accel), np.empty_like(accel)
        state = self._cmd_state if self._cmd_state is not None else v[0].copy()
        for i in range(accel.shape[0]):
            cmd_raw[i] = state + dt[i] * accel[i]
            cmd[i] = saturate(cmd_raw[i, 0], cmd_raw[i, 1], cfg)
            state = cmd[i]
        self._cmd_state = state.copy()
        return cmd_raw, cmd

    # -- the entry points ------------------------------------------------------------------------------

    def open_loop(
        self,
        t: np.ndarray,
        dt: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray,
        v_x: np.ndarray,
        omega: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """The law over every tick at once, for states that do not depend on the commands (the open-loop
        re-simulation). Leaves the controller as ``step`` tick by tick would."""
        t, dt = np.asarray(t, float), np.asarray(dt, float)
        reference, errors, v_c = self._outer(t, *(np.asarray(a, float) for a in (x, y, theta)))
        vr_dot = self._vr_dot(reference, v_c, dt)
        v = np.column_stack([v_x, omega]).astype(float, copy=False)
        inner = self._inner(v, v_c, vr_dot, dt)
        cmd_raw, cmd = self._command(v, inner["accel"], dt)
        return {
            "reference": reference[:, :5],
            "errors": errors,
            "v_c": v_c,
            "vr_dot": vr_dot,
            "v_tilde": inner["v_tilde"],
            "d_hat": inner["d_hat"],
            "tau": inner["tau"],
            "accel": inner["accel"],
            "cmd_raw": cmd_raw,
            "cmd": cmd,
            "phi_v": inner["phi_v"],
            "phi_omega": inner["phi_omega"],
            "w_v": inner["w_v"],
            "w_omega": inner["w_omega"],
        }

    def step(self, t: float, x: float, y: float, theta: float, v_x: float, omega: float, dt: float) -> ControlStep:
        """One tick of the law (``open_loop`` on a single tick)."""
        out = self.open_loop(*(np.array([a], float) for a in (t, dt, x, y, theta, v_x, omega)))
        (x_r, y_r, theta_r, v_d, omega_d), (e_x, e_y, e_th) = out["reference"][0].tolist(), out["errors"][0].tolist()
        return ControlStep(
            float(t),
            x_r,
            y_r,
            theta_r,
            v_d,
            omega_d,
            e_x,
            e_y,
            e_th,
            *(
                out[k][0]
                for k in (
                    "v_c",
                    "vr_dot",
                    "v_tilde",
                    "phi_v",
                    "phi_omega",
                    "d_hat",
                    "w_v",
                    "w_omega",
                    "tau",
                    "accel",
                    "cmd_raw",
                    "cmd",
                )
            ),
        )

    def outer(self, t: float, x: float, y: float, theta: float) -> tuple:
        """Steps 1-2 on one tick: (reference sample, e_x, e_y, e_theta, v_c)."""
        reference, errors, v_c = self._outer(*(np.array([a], float) for a in (t, x, y, theta)))
        return ReferenceSample(*reference[0].tolist()), *errors[0].tolist(), v_c[0]

    def inner(self, v: np.ndarray, v_r: np.ndarray, vr_dot: np.ndarray, dt: float) -> dict:
        """Steps 4-7 on one tick, for the velocity-loop reference ``v_r``; the weights adapt."""
        out = self._inner(*(np.asarray(a, float)[None] for a in (v, v_r, vr_dot, dt)))
        return {k: a[0] for k, a in out.items()}
