"""Columns as CSV text, byte for byte what ``pandas.DataFrame(columns).to_csv(path, index=False)`` writes,
without pandas (its import is 0.2-0.5 s of a process) and without Python code per row.

pandas writes a float as numpy's ``str`` of it, for a float64 Python's ``repr`` (the shortest text that
reads back as the same double: ``1e-05``, ``-0.0``, ``1e+16``), NaN as an empty cell, a bool as
``True``/``False``, and quotes a text cell as the csv module does (``QUOTE_MINIMAL``: a comma, a quote or a
line break in it, the quote doubled); rows end in ``\\n``."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _quoter(n_columns: int) -> Callable[[str], str]:
    """One cell's text as the csv module (pandas' writer) writes it in a row of ``n_columns``: which
    characters make it quote depends on the Python version, and a row of one empty cell is ``""``."""

    def quoted(text: str) -> str:
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([text] if n_columns == 1 else [text, ""])
        return buf.getvalue()[: -1 if n_columns == 1 else -2]

    return quoted


def _cells(values: np.ndarray, quoted: Callable[[str], str]) -> list[str]:
    kind = values.dtype.kind
    if kind == "f":
        # (numpy's str of a float64 is repr's text, and repr is the quicker; float32's is its own shortest)
        cells = list(map(repr, values.tolist())) if values.dtype == np.float64 else values.astype(str).tolist()
        if np.isnan(values).any():
            for i in np.flatnonzero(np.isnan(values)).tolist():
                cells[i] = ""
        return cells
    if kind in "iu":
        return list(map(str, values.tolist()))
    if kind == "b":
        return np.array(["False", "True"], dtype=object)[values.astype(np.intp)].tolist()
    if kind in "OU":  # text: each distinct value quoted once
        items = values.tolist()
        if not all(isinstance(s, str) for s in items):
            raise TypeError("csv_text: a text column holds something other than str")
        table = {s: quoted(s) for s in set(items)}
        return [table[s] for s in items]
    raise TypeError(f"csv_text: no CSV text for a {values.dtype} column")


def csv_text(columns: dict[str, np.ndarray]) -> str:
    """The CSV of equally long 1-D ``columns`` (float, int, bool or str), with a header line."""
    quoted = _quoter(len(columns))
    header = ",".join(quoted(name) for name in columns)
    cells = [_cells(np.asarray(v), quoted) for v in columns.values()]
    if not cells or not cells[0]:
        return header + "\n"
    return header + "\n" + "\n".join(map(",".join, zip(*cells, strict=True))) + "\n"


def write_csv(columns: dict[str, np.ndarray], path: Path) -> None:
    Path(path).write_text(csv_text(columns), encoding="utf-8", newline="")
