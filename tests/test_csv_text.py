"""pipeline.csv_text against pandas' to_csv, the writer it replaces: the same bytes."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from ddr_replay.pipeline.csv_text import csv_text


def _pandas(columns: dict) -> str:
    buf = io.StringIO()
    pd.DataFrame(columns).to_csv(buf, index=False)
    return buf.getvalue()


def test_every_kind_of_cell_as_pandas_writes_it():
    rng = np.random.default_rng(3)
    n = 20_000
    floats = rng.normal(size=n) * 10.0 ** rng.integers(-320, 308, n)  # every exponent a double has
    special = [np.nan, -0.0, 0.0, np.inf, -np.inf, 1e16, 1e-4, 9.999e-5, 5e-324, 1.0, 1e15, 2.0**53, 1e22, 1 / 3]
    floats[: len(special)] = special
    columns = {
        "t_ns": rng.integers(-(2**62), 2**62, n),
        "a,b": floats,
        'q"h': rng.normal(size=n).astype(np.float32),
        "published": rng.random(n) < 0.5,
        "sensor": np.array(rng.choice(["odom0", "a,b", 'q"u', "l\nb", "", " sp", "c\r"], n), dtype=object),
        "u8": rng.integers(0, 255, n).astype(np.uint8),
    }
    assert csv_text(columns) == _pandas(columns)
    assert csv_text({k: v[:0] for k, v in columns.items()}) == _pandas({k: v[:0] for k, v in columns.items()})
    one = {"sensor": np.array(["", "x,y", "z"], dtype=object)}  # a row of one empty cell is written ""
    assert csv_text(one) == _pandas(one)


def test_a_column_it_cannot_write_is_refused():
    with pytest.raises(TypeError, match="complex128"):
        csv_text({"z": np.ones(3, complex)})
