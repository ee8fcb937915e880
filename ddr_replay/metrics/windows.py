"""The steady-state window over which Table I's RMSEs are taken; every result states the one it used.

Rules (``t`` in seconds from the controller start):

- ``revolution`` (default, docs/method.md section 9.2): from one full revolution of the reference,
  ``2 pi / |omega|``, to the end; for references without a period, from 10 % of the run;
- ``explicit``: from ``start_s`` (and to ``end_s``) as given;
- ``laps``: from ``k`` full revolutions;
- ``auto``: the earliest time after which the position error stays within a band, the band being
  1.5 times the 95th percentile of the error over the second half of the run (what "settled" means
  for this run), never narrower than 1 mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddr_replay.errors import UsageError

RULES = ("revolution", "explicit", "laps", "auto")


class EmptyWindowError(UsageError):
    """A steady-state window, from valid numbers, that holds no sample of the run (a short log): the
    tracking metrics are skipped with this reason, what else was computed is kept."""


@dataclass(frozen=True)
class Window:
    start_s: float
    end_s: float
    rule: str

    def mask(self, t_s: np.ndarray) -> np.ndarray:
        return (t_s >= self.start_s) & (t_s <= self.end_s)

    def to_json(self) -> dict:
        return {"start_s": round(self.start_s, 6), "end_s": round(self.end_s, 6), "rule": self.rule}


def steady_state_window(
    t_s: np.ndarray,
    *,
    omega: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    laps: float | None = None,
    auto_error: np.ndarray | None = None,
    rule: str | None = None,
) -> Window:
    """Choose the window. With ``start_s``/``end_s`` the rule is explicit; with ``laps``, laps;
    with ``rule="auto"`` (and ``auto_error``: the position error at ``t_s``), automatic."""
    t_s = np.asarray(t_s, float)
    if t_s.size == 0:
        raise UsageError("no samples to take a steady-state window of")
    last = float(t_s[-1])
    if rule is None:
        rule = "explicit" if start_s is not None or end_s is not None else "laps" if laps is not None else "revolution"
    if rule not in RULES:
        raise UsageError(f"steady-state rule {rule!r}: choose one of {', '.join(RULES)}")
    if rule == "explicit":
        window = Window(
            start_s if start_s is not None else float(t_s[0]), end_s if end_s is not None else last, "explicit"
        )
    elif rule in ("revolution", "laps"):
        if rule == "laps" and laps is None:
            raise UsageError("the laps steady-state rule needs the number of laps")
        k = 1.0 if laps is None or rule == "revolution" else float(laps)
        if omega:
            window = Window(k * 2 * math.pi / abs(omega), last, f"{k:g} revolution(s) of the reference dropped")
        else:
            window = Window(float(t_s[0]) + 0.1 * (last - float(t_s[0])), last, "first 10 % dropped (no period)")
    else:
        if auto_error is None:
            raise UsageError("the automatic window needs the error to settle")
        e = np.abs(np.asarray(auto_error, float))
        half = e[t_s >= 0.5 * (t_s[0] + last)]
        band = max(1.5 * float(np.percentile(half, 95)), 1e-3)
        outside = np.flatnonzero(e > band)
        if outside.size == 0:
            start = float(t_s[0])
        elif outside[-1] + 1 < t_s.size:
            start = float(t_s[outside[-1] + 1])
        else:
            start = last  # never settles: an empty window, reported below
        window = Window(start, last, f"auto: error within {band:.4g} from here on")
    finite = math.isfinite(window.start_s) and math.isfinite(window.end_s)  # NaN bounds: validated elsewhere
    if window.end_s <= window.start_s or (finite and not np.any(window.mask(t_s))):
        raise EmptyWindowError(
            f"steady-state window [{window.start_s:.3f}, {window.end_s:.3f}] s ({window.rule}) is empty: the run "
            f"covers [{float(t_s[0]):.3f}, {last:.3f}] s after the controller start; choose a window inside it "
            "with `steady_from` and `steady_to`"
        )
    return window
