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
        rows.write(
            {
                "t_ns": np.arange(4, dtype=np.int64) + 4 * k,
                "x": np.full(4, float(k)),
                "sensor": np.array(["odom", "imu", "odom", "predict"], dtype=object),
            }
        )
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


def test_atomic_files_get_the_umask_mode_and_never_replace_a_fifo(tmp_path):
    import os
    import stat

    import pytest

    from ddr_replay.errors import OutputError
    from ddr_replay.outputs import atomic_path

    old = os.umask(0o027)
    try:
        with atomic_path(tmp_path / "a.txt") as tmp:
            tmp.write_text("a")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o640
    os.mkfifo(tmp_path / "pipe")
    with pytest.raises(OutputError, match="fifo"), atomic_path(tmp_path / "pipe") as tmp:
        tmp.write_text("b")
    assert stat.S_ISFIFO((tmp_path / "pipe").lstat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "pipe"]


def test_output_dir_removes_what_a_failed_block_wrote_only(tmp_path):
    import pytest

    from ddr_replay.outputs import atomic_path, output_dir

    out = tmp_path / "out"
    out.mkdir()
    (out / "report.md").write_text("an earlier, complete run")
    (out / "mine.txt").write_text("the user's")
    (out / ".fused.parquet.abcd1234.tmp").write_text("a killed run's")
    with pytest.raises(RuntimeError), output_dir(out, force=True, markers=("report.md",)):
        assert not (out / ".fused.parquet.abcd1234.tmp").exists()  # cleaned under the lock
        assert (out / ".ddr-replay.lock").read_text().split()[0] == str(__import__("os").getpid())
        with atomic_path(out / "table.csv") as tmp:
            tmp.write_text("new")
        raise RuntimeError("a later stage fails")
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]  # lock released too


def test_temporary_names_are_ours_only():
    from ddr_replay.outputs import is_temp_name

    assert is_temp_name(".fused.parquet.k1ll3d00.tmp") and is_temp_name(".sim.ab_cd123.tmp")
    assert not is_temp_name("fused.parquet.k1ll3d00.tmp") and not is_temp_name(".notes.tmp")
    assert not is_temp_name(".fused.parquet.K1LL3D00.tmp")


def test_arrow_table_text_columns_are_what_pyarrow_makes_of_them():
    import pyarrow as pa

    from ddr_replay.outputs import arrow_table

    one = np.empty(1000, dtype=object)
    one.fill("base_link")  # one object in every row, as the bulk decoder fills a frame id
    columns = {
        "one": one,
        "equal": np.array(["odom"] * 999 + ["od" + "om"], dtype=object),  # equal, not all the same object
        "accents": np.array(["bâse_lïnk"] * 1000, dtype=object),
        "mixed": np.array(["a"] * 999 + ["b"], dtype=object),
        "empty": np.array([""] * 1000, dtype=object),
    }
    table = arrow_table(columns)
    for name, values in columns.items():
        expected = pa.array(values.tolist())
        assert table.column(name).combine_chunks().equals(expected), name
        assert table.column(name).type == pa.string()


def test_parquet_dictionary_encodes_text_columns_only(tmp_path):
    # numbers (estimates, covariances) are nearly all distinct: a dictionary there only costs time;
    # text (frame ids) repeats: a dictionary keeps it small. The values read back unchanged either way.
    import numpy as np
    import pyarrow.parquet as pq

    from ddr_replay.outputs import write_parquet

    columns = {"t": np.arange(5000.0) * 0.1, "frame_id": np.array(["odom"] * 5000)}
    write_parquet(columns, tmp_path / "x.parquet")
    meta = pq.ParquetFile(tmp_path / "x.parquet").metadata.row_group(0)
    encodings = {meta.column(i).path_in_schema: set(meta.column(i).encodings) for i in range(meta.num_columns)}
    assert not any("DICTIONARY" in e for e in encodings["t"])
    assert any("DICTIONARY" in e for e in encodings["frame_id"])
    back = pq.read_table(tmp_path / "x.parquet")
    assert back.column("t").to_pylist() == columns["t"].tolist()
    assert back.column("frame_id").to_pylist() == ["odom"] * 5000
