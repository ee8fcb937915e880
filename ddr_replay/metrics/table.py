"""The paper's Table I: rows E_x ... E_omega, columns baseline, candidate, change (%).

``change = 100 (baseline - candidate) / baseline``: positive when the candidate is better. Several
runs per side give the mean (and the standard deviation as spread).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence

import numpy as np

from ddr_replay.metrics.tracking import ROWS

LABELS = {
    "E_x": "E_x (m)",
    "E_y": "E_y (m)",
    "E_theta": "E_theta (rad)",
    "E_v": "E_v (m/s)",
    "E_omega": "E_omega (rad/s)",
}
FORMATS = ("markdown", "csv", "latex", "json")


def build_table(baseline: list[dict], candidate: list[dict], *, labels: Sequence[str] = ("FBL", "Intelligent")) -> dict:
    """``baseline`` / ``candidate``: metric results (``E_x`` ... as RMSE numbers), one per run."""
    rows = []
    for name in ROWS:
        b = np.array([r[name] for r in baseline], float)
        c = np.array([r[name] for r in candidate], float)
        bm, cm = float(np.mean(b)), float(np.mean(c))
        rows.append(
            {
                "metric": name,
                "baseline": bm,
                "candidate": cm,
                "change_pct": 100.0 * (bm - cm) / bm if bm else None,
                "baseline_std": float(np.std(b)),
                "candidate_std": float(np.std(c)),
                "n_baseline": int(b.size),
                "n_candidate": int(c.size),
            }
        )
    windows = sorted({json.dumps(r["window"], sort_keys=True) for r in baseline + candidate})
    return {
        "labels": {"baseline": labels[0], "candidate": labels[1]},
        "rows": rows,
        "window": json.loads(windows[0]) if len(windows) == 1 else [json.loads(w) for w in windows],
    }


def _cell(mean: float, std: float, n: int, digits: int = 4) -> str:
    return f"{mean:.{digits}f}" if n < 2 else f"{mean:.{digits}f} ± {std:.{digits}f}"


def window_text(table: dict) -> str:
    """The steady-state window(s) the runs of ``table`` used, in words."""
    windows = table["window"] if isinstance(table["window"], list) else [table["window"]]
    parts = [f"[{w['start_s']:.3f}, {w['end_s']:.3f}] s after the controller start ({w['rule']})" for w in windows]
    return ("steady-state windows: " if len(parts) > 1 else "steady-state window: ") + "; ".join(parts)


def render(table: dict, fmt: str) -> str:
    lb, lc = table["labels"]["baseline"], table["labels"]["candidate"]
    if fmt == "json":
        from ddr_replay import jsonio

        return jsonio.dumps(table, indent=2)
    body = [
        (
            LABELS[r["metric"]],
            _cell(r["baseline"], r["baseline_std"], r["n_baseline"]),
            _cell(r["candidate"], r["candidate_std"], r["n_candidate"]),
            "-" if r["change_pct"] is None else f"{r['change_pct']:.2f}",
        )
        for r in table["rows"]
    ]
    head = ("Metric", lb, lc, "Change (%)")
    if fmt == "csv":
        out = io.StringIO()
        writer = csv.writer(out)
        writer.writerow(["metric", "baseline", "candidate", "change_pct"])
        for r in table["rows"]:
            writer.writerow(
                [
                    r["metric"],
                    f"{r['baseline']:.6g}",
                    f"{r['candidate']:.6g}",
                    "" if r["change_pct"] is None else f"{r['change_pct']:.4g}",
                ]
            )
        return out.getvalue()
    if fmt == "latex":
        lines = ["\\begin{tabular}{lccc}", "\\hline", " & ".join(head) + " \\\\", "\\hline"]
        lines += [" & ".join(c.replace("±", "$\\pm$").replace("_", "\\_") for c in row) + " \\\\" for row in body]
        lines += ["\\hline", "\\end{tabular}", f"% {window_text(table)}"]
        return "\n".join(lines) + "\n"
    widths = [max(len(h), *(len(row[i]) for row in body)) for i, h in enumerate(head)]

    def fmt_row(cells: tuple[str, ...]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    lines = [fmt_row(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [fmt_row(r) for r in body]
    return "\n".join([*lines, "", window_text(table)]) + "\n"
