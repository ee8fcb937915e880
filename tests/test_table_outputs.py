"""control's and scan-odom's CSV and Parquet files against pandas, the writer they replaced: the same CSV
bytes, the same frame read back; and the commands no longer import pandas."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ddr_replay.logs import open_log
from ddr_replay.pipeline.controlling import control_trace
from ddr_replay.pipeline.scanning import derive, scan_odom
from ddr_replay.scan_odometry import ScanOdometryConfig

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "sample_logs" / "create3_intelligent_rugged"
pytestmark = pytest.mark.skipif(not LOG.exists(), reason="sample log missing")


def _pandas_csv(columns: dict) -> str:
    return pd.DataFrame(columns).to_csv(index=False)


def _same_frame(path: Path, columns: dict) -> None:
    """The Parquet file reads back (through pandas) as pandas' frame of ``columns``: names, order,
    dtypes and values; and it carries no pandas metadata, as the project's other Parquet outputs."""
    table = pq.read_table(path)
    assert table.schema.metadata is None
    expected = pd.DataFrame(columns)
    got = table.to_pandas()
    assert list(got.columns) == list(expected.columns)
    assert got.dtypes.to_dict() == expected.dtypes.to_dict()
    pd.testing.assert_frame_equal(got, expected, check_exact=True)


def test_control_files_are_what_pandas_wrote(tmp_path):
    # --rate: ticks between the logged commands, so that logged_v / logged_omega hold NaN (empty cells)
    res = control_trace(LOG, state="wheel_odom", rate=100.0, out_dir=tmp_path / "out")
    columns = res.trace.columns()
    assert np.isnan(columns["logged_v"]).any() and not np.isnan(columns["logged_v"]).all()
    text = (tmp_path / "out" / "control.csv").read_bytes()
    assert text == _pandas_csv(columns).encode()
    assert b",," in text  # (the NaN cells)
    _same_frame(tmp_path / "out" / "control.parquet", columns)
    types = pq.read_table(tmp_path / "out" / "control.parquet").schema.types
    assert types[0] == pa.int64() and set(types[1:]) == {pa.float64()}


def test_scan_odom_files_are_what_pandas_wrote(tmp_path):
    with open_log(LOG) as log:
        result, _ = derive(log, config=ScanOdometryConfig(map_scans=1))
    columns = result.odometry.columns()
    assert len(result.odometry) > 100 and columns["frame_id"].dtype == object  # text columns among the numbers
    scan_odom(LOG, tmp_path / "o.csv", map_scans=1)
    assert (tmp_path / "o.csv").read_bytes() == _pandas_csv(columns).encode()
    scan_odom(LOG, tmp_path / "o.parquet", map_scans=1)
    _same_frame(tmp_path / "o.parquet", columns)
    schema = pq.read_table(tmp_path / "o.parquet").schema
    # text as Arrow string, as every other Parquet output of the project (pandas 3 wrote large_string)
    assert schema.field("frame_id").type == pa.string() and schema.field("child_frame_id").type == pa.string()
    assert pq.read_table(tmp_path / "o.parquet", columns=["frame_id"]).column(0).to_pylist() == list(
        columns["frame_id"]
    )


def test_control_and_scan_odom_do_not_import_pandas(tmp_path):
    code = (  # (the command ends in os._exit after the atexit handlers)
        "import atexit, sys\n"
        "from cli.main import main\n"
        "atexit.register(lambda: print('pandas' in sys.modules))\n"
        "sys.argv = ['ddr-replay', *sys.argv[1:]]\n"
        "main()\n"
    )
    runs = [
        ["control", str(LOG), "-o", str(tmp_path / "c"), "--state", "wheel_odom"],
        ["scan-odom", str(LOG), "-o", str(tmp_path / "o.csv"), "--map-scans", "1"],
        ["scan-odom", str(LOG), "-o", str(tmp_path / "o.parquet"), "--map-scans", "1"],
    ]
    for args in runs:
        r = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert r.stdout.splitlines()[-1] == "False", args
    assert (tmp_path / "c" / "control.parquet").is_file() and (tmp_path / "o.parquet").is_file()
