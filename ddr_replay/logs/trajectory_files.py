"""Trajectory files: TUM (``timestamp tx ty tz qx qy qz qw``, evo's format) and the CSV / Parquet
tables that ``ddr-replay export`` writes (columns ``t_ns``, ``x y z``, ``qx qy qz qw``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ddr_replay.errors import UsageError

MAX_FILE_BYTES = 2 * 1024**3  # a trajectory file larger than this is not a trajectory file


def _check(path: Path) -> None:
    if not path.is_file():
        raise UsageError("trajectory file does not exist or is not a file", path=path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise UsageError(f"trajectory file is {size} bytes; at most {MAX_FILE_BYTES} are read", path=path)


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps s, positions (n, 3), quaternions (n, 4) x y z w) of a TUM file: ``#`` comments and blank
    lines skipped, fields separated by spaces (or commas), exactly 8 per row."""
    path = Path(path)
    _check(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        raise UsageError(f"not a TUM text file (byte {err.start} is not UTF-8)", path=path) from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.replace(",", " ").split()
        if len(fields) != 8:
            raise UsageError(
                f"line {lineno} has {len(fields)} fields; TUM rows are 'timestamp tx ty tz qx qy qz qw' (8)", path=path
            )
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            raise UsageError(f"line {lineno}: {line[:60]!r} is not 8 numbers", path=path) from None
    if not rows:
        raise UsageError("no poses (a TUM file holds 'timestamp tx ty tz qx qy qz qw' rows)", path=path)
    m = np.asarray(rows, dtype=float)
    return m[:, 0], m[:, 1:4], m[:, 4:8]


TABLE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")


def read_table(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps s, positions, quaternions) of an exported CSV or Parquet table of poses."""
    path = Path(path)
    _check(path)
    import pandas as pd

    from ddr_replay.records import stamps_s

    try:
        frame = pd.read_parquet(path) if path.suffix.lower() == ".parquet" else pd.read_csv(path)
    except Exception as err:  # pandas and pyarrow raise many types for a file that is not a table
        raise UsageError(
            f"not a readable {'Parquet' if path.suffix.lower() == '.parquet' else 'CSV'} table "
            f"({type(err).__name__}: {str(err).splitlines()[0][:80] if str(err) else ''})",
            path=path,
        ) from None
    missing = [c for c in ("t_ns", *TABLE_COLUMNS) if c not in frame.columns]
    if missing:
        raise UsageError(
            f"columns {', '.join(missing)} missing; a pose table has t_ns, x, y, z, qx, qy, qz, qw "
            "(as `ddr-replay export` writes it)",
            path=path,
        )
    try:
        t_ns = frame["t_ns"].to_numpy(dtype=np.int64)
        values = frame[list(TABLE_COLUMNS)].to_numpy(dtype=float)
    except (TypeError, ValueError):
        raise UsageError("t_ns must hold integers and x..qw numbers", path=path) from None
    return stamps_s(t_ns), values[:, :3], values[:, 3:]


def read_trajectory_file(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """TUM by default; CSV and Parquet tables by their suffix."""
    from ddr_replay.checks import MAX_MAGNITUDE

    path = Path(path)
    t, position, orientation = read_table(path) if path.suffix.lower() in (".csv", ".parquet") else read_tum(path)
    huge = np.abs(position) > MAX_MAGNITUDE  # finite, but its squares overflow: NaN errors, exit 0
    if huge.any():
        row = int(np.flatnonzero(huge.any(axis=1))[0])
        raise UsageError(
            f"pose {row + 1}: position {position[row].tolist()} exceeds {MAX_MAGNITUDE:g} m; not a trajectory",
            path=path,
        )
    return t, position, orientation


def write_tum(path: Path, t_ns: np.ndarray, position: np.ndarray, orientation: np.ndarray) -> None:
    """TUM rows, stamps written exactly from the nanoseconds (``sec.nanosec``)."""
    sec = t_ns // 1_000_000_000
    nsec = t_ns % 1_000_000_000
    with Path(path).open("w", encoding="ascii") as f:
        for s, ns, p, q in zip(sec.tolist(), nsec.tolist(), position.tolist(), orientation.tolist(), strict=True):
            f.write(f"{s}.{ns:09d} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n")
