"""The compiled loop of the fast engine (numba). Imported only when the fast engine first runs:
importing this module compiles it, or loads it from numba's on-disk cache."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np

from ddr_replay.estimation.codes import EVENT_PREDICT, STATUS_EMPTY, STATUS_INITIALIZED, STATUS_REJECTED, STATUS_USED
from ddr_replay.estimation.kernel_args import Control, Events, Model, Outputs, Rows

njit = nb.njit(cache=True, fastmath=False, nogil=True)


def lean_cache_load(dispatcher: Any) -> None:
    """Load ``dispatcher``'s cached machine code without setting up numba's compiler. numba's cache
    load first refreshes the CPU target: it imports every lowering and typing registry (arrays,
    random, typed containers, and scipy.linalg for its BLAS check), 0.2-0.5 s of a process, which only
    compiling needs. Running cached code needs the runtime (NRT) symbols alone. A cache miss still
    compiles as ever (numba's compiler refreshes the target itself); with caching off, nothing changes."""
    from numba.core.caching import FunctionCache
    from numba.core.runtime import rtsys

    if not isinstance(getattr(dispatcher, "_cache", None), FunctionCache):
        return
    cache: Any = dispatcher._cache
    if not hasattr(cache, "_load_overload"):
        return

    numba_load = cache.load_overload

    def load_overload(sig: Any, target_context: Any) -> Any:
        try:
            rtsys.initialize(target_context)
            with cache._guard_against_spurious_io_errors():
                return cache._load_overload(sig, target_context)
        except Exception:  # numba's private names moved (another release): its own load, as ever
            return numba_load(sig, target_context)

    cache.load_overload = load_overload


PI = math.pi
TWO_PI = 2.0 * math.pi


class PredictWork(NamedTuple):
    """predict's scratch arrays, allocated once per run."""

    F: np.ndarray  # (15, 15) transition
    J: np.ndarray  # (15, 15) its Jacobian
    T: np.ndarray  # (15, 15) J P
    TT: np.ndarray  # (15, 15) its transpose
    U: np.ndarray  # (15, 15) J T^T
    nz: np.ndarray  # (15, 15) J's nonzero columns per row
    nnz: np.ndarray  # (15,) their count
    uacc: np.ndarray  # (6,) control accelerations
    xn: np.ndarray  # (15,) the predicted state


def _table(rows: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    out = np.full((15, max(len(r) for r in rows)), -1, np.int64)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out, np.array([len(r) for r in rows], np.int64)


# The entries of F and J that can be nonzero, row by row in increasing column order (the diagonal
# included). predict writes these and only these (F and J start as the identity), and its sums skip
# the ones that are exactly zero, as the dense loops over all 225 entries did.
_F_ROWS = [
    [0, 6, 7, 8, 12, 13, 14],
    [1, 6, 7, 8, 12, 13, 14],
    [2, 6, 7, 8, 12, 13, 14],
    [3, 9, 10, 11],
    [4, 10, 11],
    [5, 10, 11],
    [6, 12],
    [7, 13],
    [8, 14],
    *([i] for i in range(9, 15)),
]
_J_ROWS = [
    [0, 3, 4, 5, 6, 7, 8, 12, 13, 14],
    [1, 3, 4, 5, 6, 7, 8, 12, 13, 14],
    [2, 3, 4, 6, 7, 8, 12, 13, 14],
    [3, 4, 9, 10, 11],
    [3, 4, 10, 11],
    [3, 4, 5, 10, 11],
    *_F_ROWS[6:],
]
F_COLS, F_N = _table(_F_ROWS)
J_COLS, J_N = _table(_J_ROWS)


@njit
def normalize(a: float) -> float:
    r: float = np.fmod(a + PI, TWO_PI)  # C fmod: the sign of the dividend
    return r + PI if r <= 0.0 else r - PI


@njit
def control_acc(v: float, u: float, acc_lim: float, acc_gain: float, dec_lim: float, dec_gain: float) -> float:
    e = u - v
    sp = u if abs(e) <= abs(u) + 0.01 else 0.0
    if abs(sp) < abs(v):
        lim, gain = dec_lim, dec_gain
    else:
        lim, gain = acc_lim, acc_gain
    a = gain * e
    return min(max(a, -lim), lim)


@njit
def sparse_times(J: np.ndarray, nz: np.ndarray, nnz: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = J B, with row i of J given by its nonzero columns nz[i, :nnz[i]] (increasing): each row
    of out sums whole rows of B, in that order."""
    for i in range(15):
        for j in range(15):
            out[i, j] = 0.0
        for c in range(nnz[i]):
            k = nz[i, c]
            jik = J[i, k]
            for j in range(15):
                out[i, j] += jik * B[k, j]


@njit
def predict(
    x: np.ndarray, P: np.ndarray, dt: float, model: Model, ctrl: Control, cmd: np.ndarray, w: PredictWork
) -> None:
    """x and P advanced by ``dt`` seconds (in place), with the command ``cmd`` where use_control."""
    Q, dynamic, use_ctrl, ccfg = model.Q, model.dynamic_q, ctrl.enabled, ctrl.axes
    F, J, T, TT, U, nz, nnz, uacc, xn = w.F, w.J, w.T, w.TT, w.U, w.nz, w.nnz, w.uacc, w.xn
    for i in range(6):
        uacc[i] = 0.0
    if use_ctrl:
        for i in range(6):
            if ccfg[i]:
                uacc[i] = control_acc(
                    x[6 + i], cmd[i], ctrl.acc_lim[i], ctrl.acc_gain[i], ctrl.dec_lim[i], ctrl.dec_gain[i]
                )
    sr, cr = math.sin(x[3]), math.cos(x[3])
    sp, cp = math.sin(x[4]), math.cos(x[4])
    sy, cy = math.sin(x[5]), math.cos(x[5])
    cpi = 1.0 / cp
    tp = sp * cpi
    h = 0.5 * dt * dt
    r00, r01, r02 = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    r10, r11, r12 = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    r20, r21, r22 = -sp, cp * sr, cp * cr
    F[0, 6], F[0, 7], F[0, 8] = r00 * dt, r01 * dt, r02 * dt
    F[1, 6], F[1, 7], F[1, 8] = r10 * dt, r11 * dt, r12 * dt
    F[2, 6], F[2, 7], F[2, 8] = r20 * dt, r21 * dt, r22 * dt
    F[0, 12], F[0, 13], F[0, 14] = r00 * h, r01 * h, r02 * h
    F[1, 12], F[1, 13], F[1, 14] = r10 * h, r11 * h, r12 * h
    F[2, 12], F[2, 13], F[2, 14] = r20 * h, r21 * h, r22 * h
    F[3, 9] = dt
    F[3, 10] = sr * tp * dt
    F[3, 11] = cr * tp * dt
    F[4, 10] = cr * dt
    F[4, 11] = -sr * dt
    F[5, 10] = sr * cpi * dt
    F[5, 11] = cr * cpi * dt
    F[6, 12] = dt
    F[7, 13] = dt
    F[8, 14] = dt
    vx, vy, vz, vpitch, vyaw = x[6], x[7], x[8], x[10], x[11]
    ax, ay, az = x[12], x[13], x[14]
    for i in range(15):
        for c in range(F_N[i]):
            j = F_COLS[i, c]
            J[i, j] = F[i, j]

    def d(a: float, b: float, c: float) -> float:
        dj: float = (a * vx + b * vy + c * vz) * dt + (a * ax + b * ay + c * az) * h  # x's entries: Any to mypy
        return dj

    J[0, 3] = d(0.0, cy * sp * cr + sy * sr, -cy * sp * sr + sy * cr)
    J[0, 4] = d(-cy * sp, cy * cp * sr, cy * cp * cr)
    J[0, 5] = d(-sy * cp, -sy * sp * sr - cy * cr, -sy * sp * cr + cy * sr)
    J[1, 3] = d(0.0, sy * sp * cr - cy * sr, -sy * sp * sr - cy * cr)
    J[1, 4] = d(-sy * sp, sy * cp * sr, sy * cp * cr)
    J[1, 5] = d(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr)
    J[2, 3] = d(0.0, cp * cr, -cp * sr)
    J[2, 4] = d(-cp, -sp * sr, -sp * cr)
    J[3, 3] = 1.0 + (cr * tp * vpitch - sr * tp * vyaw) * dt
    J[3, 4] = (cpi * cpi * sr * vpitch + cpi * cpi * cr * vyaw) * dt
    J[4, 3] = (-sr * vpitch - cr * vyaw) * dt
    J[5, 3] = (cr * cpi * vpitch - sr * cpi * vyaw) * dt
    J[5, 4] = (sr * tp * cpi * vpitch + cr * tp * cpi * vyaw) * dt
    qscale = 1.0
    if dynamic:
        n2 = 0.0
        for i in range(6, 12):
            n2 += x[i] * x[i]
        qscale = n2
    if use_ctrl:
        for i in range(3):
            if ccfg[3 + i]:
                x[9 + i] += uacc[3 + i] * dt
            if ccfg[i]:
                x[12 + i] = uacc[i]
    for i in range(15):
        s = 0.0
        for c in range(F_N[i]):
            j = F_COLS[i, c]
            if F[i, j] != 0.0:
                s += F[i, j] * x[j]
        xn[i] = s
    for i in range(15):
        x[i] = xn[i]
    for i in range(3, 6):
        x[i] = normalize(x[i])
    # T = J P, then P = T J^T + dt Q. J is sparse: its nonzero columns per row, in increasing order,
    # so the sums take the same terms in the same order as the dense products that skip zeros. The
    # loops run over whole rows (j innermost, contiguous): each element's sum is unchanged, term for
    # term, and the rows vectorize.
    for i in range(15):
        n = 0
        for c in range(J_N[i]):
            k = J_COLS[i, c]
            if J[i, k] != 0.0:
                nz[i, n] = k
                n += 1
        nnz[i] = n
    sparse_times(J, nz, nnz, P, T)
    # P[i, j] = sum_k T[i, k] J[j, k]: as U = J T^T row by row (U[j, i] = P[i, j])
    for i in range(15):
        for j in range(15):
            TT[j, i] = T[i, j]
    sparse_times(J, nz, nnz, TT, U)
    for i in range(15):
        for j in range(15):
            q = Q[i, j]
            if dynamic and i < 6 and j < 6:
                q = q * qscale
            P[i, j] = U[j, i] + dt * q


@njit
def invert(S: np.ndarray, m: int, Sinv: np.ndarray) -> float:
    """Sinv = S^-1 (Gauss-Jordan, partial pivoting); returns log |det S| (the sum of the log pivots)."""
    A = S[:m, :m].copy()
    logdet = 0.0
    for i in range(m):
        for j in range(m):
            Sinv[i, j] = 1.0 if i == j else 0.0
    for c in range(m):
        p = c
        best = abs(A[c, c])
        for r in range(c + 1, m):
            if abs(A[r, c]) > best:
                best = abs(A[r, c])
                p = r
        if p != c:
            for j in range(m):
                A[c, j], A[p, j] = A[p, j], A[c, j]
                Sinv[c, j], Sinv[p, j] = Sinv[p, j], Sinv[c, j]
        piv = A[c, c]
        logdet += math.log(abs(piv))
        for j in range(m):
            A[c, j] /= piv
            Sinv[c, j] /= piv
        for r in range(m):
            if r != c:
                f = A[r, c]
                if f != 0.0:
                    for j in range(m):
                        A[r, j] -= f * A[c, j]
                        Sinv[r, j] -= f * Sinv[c, j]
    return logdet


@njit
def kernel(
    events: Events,
    rows: Rows,
    model: Model,
    ctrl: Control,
    x: np.ndarray,
    P: np.ndarray,
    initialized: bool,
    last: int | np.int64,
    out: Outputs,
) -> tuple[bool, int | np.int64]:
    """Every event of the schedule in order: x and P (in place) from ``initialized`` at ``last``;
    returns whether the filter is initialised and its last time afterwards."""
    kinds, ev_index, ev_t, ev_output, cmds = events
    z_all, mask_all, block_all, part_all, twod_all, thr2_all, lever_all, grav_all = rows
    gravity, two_d_idx, two_d_var = model.gravity, model.two_d_idx, model.two_d_var
    out_t, out_x, out_pd, out_ev, out_pose, out_twist, status, nis, innov, logdet_s = out
    work = PredictWork(
        np.eye(15),
        np.eye(15),
        np.zeros((15, 15)),
        np.zeros((15, 15)),
        np.zeros((15, 15)),
        np.zeros((15, 15), np.int64),
        np.zeros(15, np.int64),
        np.zeros(6),
        np.zeros(15),
    )
    T = work.T  # the update's K R product reuses it
    R = np.zeros((15, 15))
    S = np.zeros((15, 15))
    Sinv = np.zeros((15, 15))
    K = np.zeros((15, 15))
    AP = np.zeros((15, 15))
    KT = np.zeros((15, 15))
    Rs = np.zeros((15, 15))
    idx = np.zeros(15, np.int64)
    z = np.zeros(15)
    y = np.zeros(15)
    offsets = (0, 6, 12)
    orow = 0
    for e in range(kinds.shape[0]):
        t = ev_t[e]
        if kinds[e] == EVENT_PREDICT:
            if initialized and t > last:
                predict(x, P, (t - last) * 1e-9, model, ctrl, cmds[e], work)
                last = t
        else:
            jm = ev_index[e]
            two_d = twod_all[jm]
            for i in range(15):
                z[i] = z_all[jm, i]
            if lever_all[jm, 0] != 0.0 or lever_all[jm, 1] != 0.0 or lever_all[jm, 2] != 0.0:
                lx, ly, lz = lever_all[jm, 0], lever_all[jm, 1], lever_all[jm, 2]
                wx, wy, wz = x[9], x[10], x[11]
                z[6] += ly * wz - lz * wy
                z[7] += lz * wx - lx * wz
                if not two_d:
                    z[8] += lx * wy - ly * wx
            if grav_all[jm]:
                sr, cr = math.sin(x[3]), math.cos(x[3])
                sp, cp = math.sin(x[4]), math.cos(x[4])
                # R(state)^T (0, 0, g): the third row of R times g (yaw does not enter)
                z[12] -= -sp * gravity
                z[13] -= cp * sr * gravity
                if not two_d:
                    z[14] -= cp * cr * gravity
            # the 15 x 15 measurement covariance of this row
            for i in range(15):
                for j in range(15):
                    R[i, j] = 0.0
            o = offsets[part_all[jm]]
            k6 = 3 if part_all[jm] == 2 else 6
            for i in range(k6):
                for j in range(k6):
                    R[o + i, o + j] = block_all[jm, i, j]
            if two_d:
                for i in two_d_idx:
                    R[i, i] = two_d_var
            if not initialized:
                for i in range(15):
                    if mask_all[jm, i]:
                        x[i] = z[i]
                        for j in range(15):
                            if mask_all[jm, j]:
                                P[i, j] = R[i, j]
                initialized = True
                last = t
                status[jm] = STATUS_INITIALIZED
            else:
                delta = t - last
                if delta > 0:
                    predict(x, P, delta * 1e-9, model, ctrl, cmds[e], work)
                m = 0
                for i in range(15):
                    if mask_all[jm, i] and math.isfinite(z[i]):
                        idx[m] = i
                        m += 1
                if m == 0:
                    status[jm] = STATUS_EMPTY
                else:
                    for a in range(m):
                        ia = idx[a]
                        yv = z[ia] - x[ia]
                        if ia == 3 or ia == 4 or ia == 5:
                            yv = normalize(yv)
                        y[a] = yv
                        innov[jm, ia] = yv
                        for b in range(m):
                            rv = R[ia, idx[b]]
                            if a == b:
                                rv = abs(rv)
                                if rv < 1e-9:
                                    rv = 1e-9
                            S[a, b] = P[ia, idx[b]] + rv
                            Rs[a, b] = rv  # the clamped R, kept for the Joseph term
                    logdet_s[jm] = invert(S, m, Sinv)
                    d2 = 0.0
                    for a in range(m):
                        s = 0.0
                        for b in range(m):
                            s += Sinv[a, b] * y[b]
                        d2 += y[a] * s
                    nis[jm] = d2
                    if d2 >= thr2_all[jm]:
                        status[jm] = STATUS_REJECTED
                    else:
                        # The products run with j innermost over contiguous rows (they vectorize);
                        # each element's sum takes the same terms in the same order.
                        # K = P H^T S^-1  (15 x m)
                        for i in range(15):
                            for b in range(m):
                                K[i, b] = 0.0
                            for a in range(m):
                                pia = P[i, idx[a]]
                                for b in range(m):
                                    K[i, b] += pia * Sinv[a, b]
                        for i in range(15):
                            s = 0.0
                            for a in range(m):
                                s += K[i, a] * y[a]
                            x[i] += s
                        # AP = (I - K H) P = P - K P[idx, :]
                        for i in range(15):
                            for j in range(15):
                                AP[i, j] = P[i, j]
                            for a in range(m):
                                kia = K[i, a]
                                r = idx[a]
                                for j in range(15):
                                    AP[i, j] -= kia * P[r, j]
                        # P = AP (I - K H)^T + K R K^T = AP - AP[:, idx] K^T + (K R) K^T
                        for i in range(15):
                            for b in range(m):
                                T[i, b] = 0.0
                            for a in range(m):
                                kia = K[i, a]
                                for b in range(m):
                                    T[i, b] += kia * Rs[a, b]  # K R
                        for a in range(m):
                            for j in range(15):
                                KT[a, j] = K[j, a]
                        for i in range(15):
                            for j in range(15):
                                P[i, j] = AP[i, j]
                            for a in range(m):
                                c = T[i, a] - AP[i, idx[a]]
                                for j in range(15):
                                    P[i, j] += c * KT[a, j]
                        for i in range(3, 6):
                            x[i] = normalize(x[i])
                        status[jm] = STATUS_USED
                if delta >= 0:
                    last = t
        out_t[e] = last if initialized else t
        if initialized:
            for i in range(15):
                out_x[e, i] = x[i]
                out_pd[e, i] = P[i, i]
        if ev_output[e]:
            out_ev[orow] = e
            for i in range(6):
                for j in range(6):
                    out_pose[orow, i, j] = P[i, j]
                    out_twist[orow, i, j] = P[6 + i, 6 + j]
            orow += 1
    return initialized, last


lean_cache_load(kernel)
