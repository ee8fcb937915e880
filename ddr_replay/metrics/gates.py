"""Regression gates: ``--fail-if "E_x>0.05"`` fails (exit 1) when the named number breaks the bound."""

from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass

from ddr_replay.errors import UsageError

# what a gate can bound: metrics' steady-state errors (Table I's rows, then the path-frame ones);
# table gives the first five
GATED_METRICS = ("E_x", "E_y", "E_theta", "E_v", "E_omega", "along_track", "cross_track", "heading")
TABLE_METRICS = GATED_METRICS[:5]

_OPS = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le, "==": operator.eq}
_GATE = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*(>=|<=|==|>|<)\s*([-+0-9.eE]+)\s*$")


@dataclass(frozen=True)
class Gate:
    metric: str
    op: str
    value: float
    text: str

    def failed(self, values: dict[str, float]) -> str | None:
        """A one-line reason when the gate fails, else None."""
        if self.metric not in values:
            raise UsageError(f"`fail_if` {self.text!r}: no metric {self.metric} (metrics: {', '.join(values)})")
        actual = values[self.metric]
        if actual is None or not isinstance(actual, int | float) or not math.isfinite(actual):
            # NaN compares false with everything: a gate on it would always pass
            return f"{self.metric} is {_name(actual)}, not a number to compare ({self.text})"
        if _OPS[self.op](actual, self.value):
            return f"{self.metric} = {actual:.6g} {self.op} {self.value:g}"
        return None


def parse_gate(text: str) -> Gate:
    m = _GATE.match(text)
    if not m:
        raise UsageError(f'`fail_if` {text!r}: write METRIC OP NUMBER, e.g. "E_x>0.05" (OP: > >= < <= ==)')
    try:
        bound = float(m.group(3))
    except ValueError:
        raise UsageError(f"`fail_if` {text!r}: {m.group(3)!r} is not a number") from None
    if not math.isfinite(bound):
        raise UsageError(f"`fail_if` {text!r}: the bound {m.group(3)!r} must be a finite number")
    return Gate(m.group(1), m.group(2), bound, text)


def _name(value: object) -> str:
    if value is None:
        return "missing (null)"
    if isinstance(value, float) and math.isnan(value):
        return "NaN"
    return repr(value)
