"""Outputs appear whole or not at all."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq

from ddr_replay.outputs import ParquetRows, write_parquet


def test_parquet_rows_appear_on_close_only(tmp_path):
    out = tmp_path / "fused.parquet"
    rows = ParquetRows(out)
    assert not rows.close() and not out.exists()  # nothing written: no file
    rows = ParquetRows(out)
    for k in range(3):
        rows.write({"t_ns": np.arange(4, dtype=np.int64) + 4 * k, "x": np.full(4, float(k)),
                    "sensor": np.array(["odom", "imu", "odom", "predict"], dtype=object)})
        assert not out.exists()
    assert rows.close()
    table = pq.read_table(out)
    assert table.num_rows == 12 and table.column("t_ns").to_pylist() == list(range(12))
    assert table.column("sensor").to_pylist()[:2] == ["odom", "imu"]
    assert list(tmp_path.iterdir()) == [out]  # no temporary left beside it


def test_parquet_rows_discarded_leave_nothing(tmp_path):
    out = tmp_path / "fused.parquet"
    write_parquet({"a": np.arange(3)}, out)  # an earlier run's file stays as it was
    rows = ParquetRows(out)
    rows.write({"a": np.arange(5)})
    rows.discard()
    assert pq.read_table(out).num_rows == 3
    assert list(tmp_path.iterdir()) == [out]
