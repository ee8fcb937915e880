"""Sensor time offsets from the data: cross-correlation of yaw rates (``ddr-replay sync``).

Every sensor that sees the robot turn gives a yaw rate: a gyro or a twist directly, a pose source by
differentiating its unwrapped yaw (the rate between two poses belongs to their midpoint). Against a
reference rate (the wheel odometry), the offset ``tau`` that maximises the normalised correlation of
``ref(t)`` and ``sig(t + tau)`` is how late the sensor's stamps are: ``tau > 0`` means its stamps
are late, subtract it to align (``--time-offset TOPIC=tau``).

The search: the correlation at ``COARSE_STEP_S`` steps over ``[-max_offset, max_offset]`` (the
signal linearly interpolated at the reference's stamps, both with their mean and linear trend
removed over the overlap), then a fine scan at ``FINE_STEP_S`` around the best step and a parabola
through the fine peak: sub-millisecond, far below either sensor's sample period. The standard
error is a leave-one-block-out jackknife over ``BLOCKS`` contiguous blocks of the overlap.

An offset is reported only when the data pin it down (else ``observable`` is False, with why):

- rotation: the reference's yaw rate, smoothed over ``SMOOTH_S`` (what noise cannot fake), varies by
  at least ``MIN_RATE_STD`` rad/s (std over the overlap); a straight run does not;
- the peak correlation is at least ``MIN_CORRELATION``;
- no other local maximum outside the main lobe reaches ``MAX_SECOND_PEAK`` of the peak (ambiguous);
- the peak is not at the search bound (the offset may be beyond ``--max-offset``);
- the jackknife standard error is at most ``MAX_STD_S``.

Pure functions over arrays: nothing here opens a log (``ddr_replay.pipeline.syncing`` does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRID_S = 0.002  # common grid both rates are resampled on
BLOCKS = 10
SMOOTH_S = 0.1  # band pass: changes faster than noise averaged over this ...
TREND_S = 8.0  # ... and slower than this are what the correlation sees
MIN_RATE_STD = 0.01  # rad/s, of the band-passed yaw rate
MIN_CORRELATION = 0.8
MAX_SECOND_PEAK = 0.9  # of the main peak
MAX_STD_S = 0.02
MIN_OVERLAP_S = 5.0
DEFAULT_MAX_OFFSET_S = 0.5


@dataclass(frozen=True)
class YawRate:
    """A yaw-rate signal: ``t_s`` seconds (increasing, any common origin), ``rate`` rad/s."""

    t_s: np.ndarray
    rate: np.ndarray
    method: str  # "gyro", "twist", "poses (differentiated)"

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True)
class OffsetEstimate:
    offset_s: float | None  # None unless observable
    std_s: float | None
    correlation: float | None  # at the peak
    observable: bool
    reason: str | None  # why not observable
    raw_offset_s: float | None = None  # the peak even where not observable (to show, never to apply)
    second_peak: float | None = None  # highest other local maximum, relative to the peak
    rate_std: float | None = None  # smoothed reference yaw-rate std over the overlap (rad/s)
    overlap_s: float = 0.0

    def to_json(self) -> dict:
        def r(v: float | None, d: int) -> float | None:
            return None if v is None or not math.isfinite(v) else round(float(v), d)

        return {
            "offset_s": r(self.offset_s, 6),
            "std_s": r(self.std_s, 6),
            "correlation": r(self.correlation, 4),
            "observable": self.observable,
            "reason": self.reason,
            "peak_offset_s": r(self.raw_offset_s, 6),
            "second_peak_ratio": r(self.second_peak, 4),
            "rate_std": r(self.rate_std, 5),
            "overlap_s": round(self.overlap_s, 3),
        }


def yaw_from_quaternions(q: np.ndarray) -> np.ndarray:
    """Yaw (rad) of ROS-order quaternions ``(n, 4)``."""
    from ddr_replay import geometry

    return np.asarray(geometry.yaw(q))


def rate_from_poses(t_s: np.ndarray, yaw: np.ndarray) -> YawRate:
    """Yaw rate by differentiating an unwrapped yaw: each rate at the midpoint of its two poses."""
    t_s, yaw = _finite_sorted(t_s, yaw)
    if t_s.size < 3:
        return YawRate(np.zeros(0), np.zeros(0), "poses (differentiated)")
    dt = np.diff(t_s)
    keep = dt > 0
    unwrapped = np.unwrap(yaw)
    rate = np.diff(unwrapped)[keep] / dt[keep]
    mid = 0.5 * (t_s[1:] + t_s[:-1])[keep]
    return YawRate(mid, rate, "poses (differentiated)")


def rate_signal(t_s: np.ndarray, rate: np.ndarray, method: str) -> YawRate:
    t_s, rate = _finite_sorted(t_s, rate)
    return YawRate(t_s, rate, method)


def _finite_sorted(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t, v = np.asarray(t, float), np.asarray(v, float)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if t.size > 1:  # repeated stamps: keep the first
        first = np.concatenate(([True], np.diff(t) > 0))
        t, v = t[first], v[first]
    return t, v


def _moving_average(v: np.ndarray, k: int) -> np.ndarray:
    """Centred moving average over ``k`` samples (odd; zero phase), edges averaged over what there is."""
    if k <= 1:
        return v
    half = k // 2
    c = np.concatenate(([0.0], np.cumsum(v)))
    i = np.arange(v.size)
    lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, v.size)
    mean: np.ndarray = (c[hi] - c[lo]) / (hi - lo)
    return mean


def band_pass(v: np.ndarray, step_s: float) -> np.ndarray:
    """What the correlation looks at: the yaw rate smoothed over ``SMOOTH_S`` (noise) minus its
    average over ``TREND_S`` (a constant turn, a start-up step, a gyro bias): its changes. Both
    averages are centred, so the filter moves nothing in time."""

    def odd(s: float) -> int:
        return 2 * round(s / step_s / 2) + 1

    changes: np.ndarray = _moving_average(v, odd(SMOOTH_S)) - _moving_average(v, odd(TREND_S))
    return changes


def _windowed_sums(x: np.ndarray, width: int) -> np.ndarray:
    c = np.concatenate(([0.0], np.cumsum(x)))
    return c[width:] - c[:-width]


def _xcorr(r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``out[L] = sum_i r[i] s[i + L]`` for L = 0 .. len(s) - len(r), by FFT. A circular correlation of
    len(s) points holds these lags without wrapping (i + L < len(s)); a 5-smooth length keeps the FFT
    fast (on a 10-minute log a sixth of the time of the zero-padded power of two)."""
    size = _smooth_length(s.size)
    f = np.fft.irfft(np.fft.rfft(s, size) * np.conj(np.fft.rfft(r, size)), size)
    return f[: s.size - r.size + 1]


def _smooth_length(n: int) -> int:
    """The least length >= n whose only prime factors are 2, 3 and 5 (scipy.fft.next_fast_len's job, but
    importing scipy.fft takes 0.2 s, a third of a sync process)."""
    while True:
        m = n
        for p in (2, 3, 5):
            while m % p == 0:
                m //= p
        if m == 1:
            return n
        n += 1


def estimate_offset(ref: YawRate, sig: YawRate, *, max_offset: float = DEFAULT_MAX_OFFSET_S) -> OffsetEstimate:
    """How late ``sig``'s stamps are against ``ref``'s (seconds), by yaw-rate cross-correlation.

    Both are resampled on a ``GRID_S`` grid and band-passed (``band_pass``); the normalised
    correlation of ``ref(t)`` and ``sig(t + tau)`` is taken at every grid step of ``tau`` in
    ``[-max_offset, max_offset]`` and a parabola through the best three gives the peak."""
    if len(ref) < 10 or len(sig) < 10:
        return OffsetEstimate(None, None, None, False, "too few samples")
    h = GRID_S
    m = math.ceil(max_offset / h)
    lo, hi = max(ref.t_s[0], sig.t_s[0]), min(ref.t_s[-1], sig.t_s[-1])
    total = math.floor((hi - lo) / h) + 1 if hi > lo else 0
    # Both filtered over the whole common grid; compared away from its ends, where the averages
    # would be over fewer samples in one than in the other.
    e = math.ceil(0.5 * TREND_S / h) + m
    n = total - 2 * e
    overlap = max(0.0, n * h)
    if overlap < MIN_OVERLAP_S:
        return OffsetEstimate(
            None,
            None,
            None,
            False,
            f"the topics overlap {overlap:.1f} s once {TREND_S / 2 + max_offset:g} s are left at "
            f"either end (at least {MIN_OVERLAP_S:g} s needed)",
            overlap_s=overlap,
        )
    grid = lo + h * np.arange(total)
    r = band_pass(np.interp(grid, ref.t_s, ref.rate), h)[e : e + n]
    s = band_pass(np.interp(grid, sig.t_s, sig.rate), h)[e - m : e + n + m]
    rate_std = float(min(np.std(r), np.std(s[m : m + n])))
    num = _xcorr(r, s)  # lags -m .. m
    s2 = _windowed_sums(s * s, n)
    c = num / np.sqrt(np.maximum(s2, 1e-300) * max(float(r @ r), 1e-300))
    k = int(np.argmax(c))
    tau, peak = _parabola(c, k, h, m)
    second = _second_peak(c, k)
    std = _jackknife(r, s, k, h, m) if 0 < k < c.size - 1 else math.inf
    est = dict(raw_offset_s=tau, second_peak=second, rate_std=rate_std, overlap_s=overlap)
    reason = None
    if rate_std < MIN_RATE_STD:
        reason = (
            f"too little rotation: the yaw rate's changes (std {rate_std:.4f} rad/s, band-passed) are under "
            f"{MIN_RATE_STD:g} rad/s (a straight run or a steady turn)"
        )
    elif peak < MIN_CORRELATION:
        reason = f"weak correlation: peak {peak:.2f} < {MIN_CORRELATION:g}"
    elif second >= MAX_SECOND_PEAK:
        reason = f"ambiguous: another peak reaches {second:.0%} of the best"
    elif k in (0, c.size - 1):
        reason = f"the peak is at the search bound ({tau:+.3f} s): the offset may exceed --max-offset {max_offset:g}"
    elif not math.isfinite(std) or std > MAX_STD_S:
        reason = f"uncertain: standard error {std * 1000:.1f} ms > {MAX_STD_S * 1000:g} ms"
    if reason is not None:
        return OffsetEstimate(None, None, peak, False, reason, **est)
    return OffsetEstimate(tau, std, peak, True, None, **est)


def _parabola(c: np.ndarray, k: int, h: float, m: int) -> tuple[float, float]:
    if 0 < k < c.size - 1:
        y0, y1, y2 = c[k - 1], c[k], c[k + 1]
        denom = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / denom if denom < 0 else 0.0
        return float((k - m + shift) * h), float(y1 - 0.25 * (y0 - y2) * shift)
    return float((k - m) * h), float(c[k])


def _second_peak(c: np.ndarray, k: int) -> float:
    """The highest local maximum outside the main lobe (where ``c`` first stops falling on either
    side of the peak), relative to the peak; 0 when there is none."""
    left = k
    while left > 0 and c[left - 1] <= c[left]:
        left -= 1
    right = k
    while right < c.size - 1 and c[right + 1] <= c[right]:
        right += 1
    inner = np.arange(1, c.size - 1)
    is_max = (c[1:-1] >= c[:-2]) & (c[1:-1] >= c[2:]) & ((inner < left) | (inner > right))
    if not is_max.any() or c[k] <= 0:
        return 0.0
    return float(max(0.0, c[1:-1][is_max].max()) / c[k])


def _jackknife(r: np.ndarray, s: np.ndarray, k: int, h: float, m: int) -> float:
    """Leave-one-block-out standard error of the peak: the three correlations around it per block."""
    n = r.size
    edges = np.linspace(0, n, BLOCKS + 1).astype(int)
    parts = np.zeros((BLOCKS, 3, 3))  # block, lag, (r s, s s, r r)
    for j, lag in enumerate((k - 1, k, k + 1)):
        seg = s[lag : lag + n]
        for b in range(BLOCKS):
            a, e = edges[b], edges[b + 1]
            parts[b, j] = (r[a:e] @ seg[a:e], seg[a:e] @ seg[a:e], r[a:e] @ r[a:e])
    total = parts.sum(axis=0)
    taus = []
    for b in range(BLOCKS):
        rest = total - parts[b]
        c3 = rest[:, 0] / np.sqrt(np.maximum(rest[:, 1] * rest[:, 2], 1e-300))
        taus.append(
            _parabola(c3, 1, h, 1 - (k - m))[0]
            if c3[1] >= max(c3[0], c3[2])
            else (k - m + (-1 if c3[0] > c3[2] else 1)) * h
        )
    v = np.asarray(taus)
    return float(math.sqrt((BLOCKS - 1) / BLOCKS * float(np.sum((v - v.mean()) ** 2))))
