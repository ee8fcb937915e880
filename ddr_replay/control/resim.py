"""Open-loop re-simulation: the controller run over a logged state stream, every tick at once
(``IntelligentController.open_loop``).

Tick alignment (the rules the closed-loop simulator follows too, so that a simulated log is
reproduced exactly):

- ticks are the log times of the logged ``/cmd_vel`` messages (default), or a fixed rate from the
  controller start;
- the controller's clock ``t`` counts from the controller start: the reference's ``t0_ns`` (a log's
  scenario gives it), else the first ``/cmd_vel``;
- the state at a tick is the latest sample stamped at or before it (zero-order hold): for the EKF,
  the state after the last measurement fused at or before the tick, not predicted forward;
- ``dt`` is the time since the previous tick (the first tick uses ``1 / rate_hz``); ticks before the
  first state sample are skipped.
"""

from __future__ import annotations

import numpy as np

from ddr_replay import records as rec
from ddr_replay.control.controller import IntelligentController
from ddr_replay.control.references import Reference
from ddr_replay.errors import DdrReplayError
from ddr_replay.scenario.controller_config import ControllerConfig


def state_at(states: rec.StateSamples, ticks_ns: np.ndarray) -> np.ndarray:
    """Index of the latest state sample at or before each tick (-1 where there is none)."""
    return np.searchsorted(states.t_ns, ticks_ns, side="right") - 1


def resimulate(
    states: rec.StateSamples,
    ticks_ns: np.ndarray,
    cfg: ControllerConfig,
    reference: Reference,
    t0_ns: int,
    *,
    logged_cmd: tuple[np.ndarray, np.ndarray] | None = None,
) -> rec.ControlTrace:
    """Step one controller over ``ticks_ns``; ``logged_cmd`` is (t_ns, (n, 2) v, omega) to compare."""
    idx = state_at(states, ticks_ns)
    keep = idx >= 0
    ticks = ticks_ns[keep]
    idx = idx[keep]
    if ticks.size == 0:
        raise DdrReplayError("no controller tick falls after the first state sample")
    ctrl = IntelligentController(cfg, reference)
    dt = np.empty(ticks.size)
    dt[0] = 1.0 / cfg.rate_hz
    dt[1:] = np.diff(ticks) / 1e9
    x, y, theta, v, omega = (
        np.asarray(a, float)[idx] for a in (states.x, states.y, states.theta, states.v, states.omega)
    )
    out = ctrl.open_loop((ticks - t0_ns) / 1e9, dt, x, y, theta, v, omega)
    logged = np.full((ticks.size, 2), np.nan)
    if logged_cmd is not None and logged_cmd[0].size:
        t_cmd, values = logged_cmd
        k = np.searchsorted(t_cmd, ticks, side="left")
        hit = (k < t_cmd.size) & (t_cmd[np.minimum(k, t_cmd.size - 1)] == ticks)
        logged[hit] = values[k[hit]]
    return rec.ControlTrace(
        t_ns=ticks, t_s=(ticks - t0_ns) / 1e9, state=np.column_stack([x, y, theta, v, omega]), logged_cmd=logged, **out
    )


def command_error(trace: rec.ControlTrace, *, max_lag_s: float = 1.0) -> dict:
    """RMSE and largest error of the re-simulated command against the logged one, and the lag (s)
    by which the logged command trails the re-simulated one (cross-correlation peak)."""
    ok = np.isfinite(trace.logged_cmd).all(axis=1)
    if not ok.any():
        return {"v_rmse": None, "omega_rmse": None, "v_max": None, "omega_max": None, "lag_s": None, "compared": 0}
    diff = trace.cmd[ok] - trace.logged_cmd[ok]
    out: dict[str, float | int | None] = {
        "v_rmse": float(np.sqrt(np.mean(diff[:, 0] ** 2))),
        "omega_rmse": float(np.sqrt(np.mean(diff[:, 1] ** 2))),
        "v_max": float(np.max(np.abs(diff[:, 0]))),
        "omega_max": float(np.max(np.abs(diff[:, 1]))),
        "compared": int(ok.sum()),
    }
    out["lag_s"] = _lag(trace.t_s[ok], trace.cmd[ok], trace.logged_cmd[ok], max_lag_s)
    return out


def _lag(t: np.ndarray, resim: np.ndarray, logged: np.ndarray, max_lag_s: float) -> float | None:
    if t.size < 4:
        return None
    dt = float(np.median(np.diff(t)))
    if dt <= 0:
        return None
    grid = np.arange(t[0], t[-1], dt)
    lags, errs = [], []
    for k in range(-int(max_lag_s / dt), int(max_lag_s / dt) + 1):
        shift = k * dt
        err = 0.0
        for c in range(2):
            a = np.interp(grid, t, resim[:, c])
            b = np.interp(grid + shift, t, logged[:, c], left=np.nan, right=np.nan)
            m = np.isfinite(b)
            if m.sum() < 3:
                err = np.inf
                break
            err += np.mean((a[m] - b[m]) ** 2)
        lags.append(shift)
        errs.append(err)
    errs_a, lags_a = np.asarray(errs), np.asarray(lags)
    if not np.isfinite(errs_a).any():
        return None
    # Among lags as good as the best (flat signals fit many), the smallest one.
    near = errs_a <= errs_a.min() * (1 + 1e-3) + 1e-15
    return float(lags_a[near][np.argmin(np.abs(lags_a[near]))])


def one_step_tracking_error(trace: rec.ControlTrace, reference: Reference) -> float:
    """RMS position error to the reference one tick later if the robot executed each command exactly
    for one period: an open-loop hint of how well a parameter set would track."""
    if len(trace) < 2:
        return float("nan")
    dt = np.diff(trace.t_s)
    x, y, th = trace.state[:-1, 0], trace.state[:-1, 1], trace.state[:-1, 2]
    v, w = trace.cmd[:-1, 0], trace.cmd[:-1, 1]
    xp = x + v * dt * np.cos(th + 0.5 * w * dt)
    yp = y + v * dt * np.sin(th + 0.5 * w * dt)
    ref = reference.at(trace.t_s[1:])
    return float(np.sqrt(np.mean((ref.x - xp) ** 2 + (ref.y - yp) ** 2)))
