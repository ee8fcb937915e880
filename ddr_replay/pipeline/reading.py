"""info and export: what a log holds, one topic as a table."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

import numpy as np

from ddr_replay.errors import TopicError, UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.trajectory_files import write_tum
from ddr_replay.outputs import arrow_table, atomic_path, output_file
from ddr_replay.pipeline.common import log_roles

EXPORT_FORMATS = ("csv", "parquet", "tum")


def info(
    path: str | Path,
    options: ReadOptions | None = None,
    *,
    profile: str | None = "create3",
    roles: dict[str, str] | None = None,
) -> dict:
    """What a log holds, as the JSON object ``ddr-replay info --json`` prints."""
    with open_log(path, options) as log:
        topics = log.topics()
        role_map = log_roles(log, profile=profile, roles=roles)
        result: dict = {
            "path": str(log.path),
            "format": log.format,
            "storage": log.storage,
            "files": [str(f) for f in log.files],
            "start_ns": log.start_ns,
            "end_ns": log.end_ns,
            "duration_s": round(log.duration_s, 9),
            "message_count": sum(t.count for t in topics.values()),
            "topics": [
                {
                    "name": t.name,
                    "type": t.msgtype,
                    "count": t.count,
                    "rate_hz": None if t.rate_hz is None else round(t.rate_hz, 3),
                    "decodable": t.decodable,
                    "problem": t.problem,
                    "definition": t.definition_source,
                }
                for t in topics.values()
            ],
            "roles": role_map.to_json(),
            "role_sources": dict(role_map.how),
            "problems": list(log.problems),
        }
        if log.salvage_notes:
            result["salvage"] = log.salvage_notes
        if log.scenario is not None:
            result["scenario"] = log.scenario
        return result


def info_many(paths: Sequence[str | Path], options: ReadOptions | None = None, **kwargs) -> list[dict]:
    return [info(p, options, **kwargs) for p in paths]


def export(
    path: str | Path,
    topic: str | Sequence[str],
    out: str | Path,
    *,
    fmt: str | None = None,
    time: str = "header",
    force: bool = False,
    options: ReadOptions | None = None,
) -> dict:
    """Write topics as tables (CSV, Parquet) or TUM trajectories; returns a summary.

    One topic goes to the file ``out``; several go into the folder ``out``, one file each, read from
    the log in one pass (``files`` in the summary)."""
    topics = [topic] if isinstance(topic, str) else list(dict.fromkeys(topic))
    if not topics:
        raise UsageError("`topic`: name at least one topic")
    out = Path(out)
    several = len(topics) > 1
    fmt = (fmt or ("parquet" if several else _format_from_suffix(out))).lower()
    if fmt not in EXPORT_FORMATS:
        raise UsageError(f"`fmt` {fmt!r}: choose one of {', '.join(EXPORT_FORMATS)}")
    log_path = Path(path)
    if not several:
        with output_file(out, inputs=[log_path], force=force, command="export"), open_log(log_path, options) as log:
            return _export(log, topics[0], out, fmt, time)
    names = {t: f"{_file_stem(t)}.{'txt' if fmt == 'tum' else fmt}" for t in topics}
    if len(set(names.values())) < len(names):
        raise UsageError(f"`topic`: {', '.join(topics)} would share file names in {out}")
    from ddr_replay.outputs import output_dir

    with (
        output_dir(out, inputs=[log_path], force=force, command="export", targets=tuple(names.values())) as folder,
        open_log(log_path, options) as log,
    ):
        log.prefetch([t for t in topics if _tf_source(t) is None])  # one pass over the storage
        files = _overlapped([partial(_read_for_export, log, t, folder / names[t], fmt, time) for t in topics])
        files = [f | {"topic": t} for f, t in zip(files, topics, strict=True)]
    return {"out": str(out), "format": fmt, "rows": sum(f["rows"] for f in files), "files": files, "time_source": time}


def _file_stem(topic: str) -> str:
    """``/odom`` -> ``odom``, ``/a/b`` -> ``a_b``, ``/tf:odom.base_link`` -> ``tf_odom.base_link``."""
    return topic.strip("/").replace("/", "_").replace(":", "_") or "topic"


def _tf_source(topic: str) -> tuple[str, str, str] | None:
    """``parse_tf_source``, imported only for a name with a ``:`` (what any TF source has): the metrics
    it lives beside take 7 ms of an export to import."""
    if ":" not in topic:
        return None
    from ddr_replay.pipeline.evaluating import parse_tf_source

    return parse_tf_source(topic)


def _export(log, topic: str, out: Path, fmt: str, time: str) -> dict:
    return _read_for_export(log, topic, out, fmt, time)()


def _overlapped(exporters: list[Callable[[], Callable[[], dict]]]) -> list[dict]:
    """Each topic read here while the ones before are written in threads (numpy's copies and pyarrow's
    encoding and compression let go of the GIL: the second core). The last topic read is written
    beside the one before, which is still being written then: at most three topics in memory."""
    from concurrent.futures import Future, ThreadPoolExecutor

    done: list[dict] = []
    with ThreadPoolExecutor(max_workers=2, thread_name_prefix="export-write") as pool:
        writing: list[Future] = []
        try:
            for read in exporters:
                write = read()
                if len(writing) == 2:
                    done.append(writing.pop(0).result())
                writing.append(pool.submit(write))
            while writing:
                done.append(writing.pop(0).result())
        finally:  # a failed read: the writes under way end before the output folder is cleaned up
            for future in writing:
                with contextlib.suppress(BaseException):
                    future.result()
    return done


def _read_for_export(log, topic: str, out: Path, fmt: str, time: str) -> Callable[[], dict]:
    """Reads ``topic`` now; returns what writes it."""
    tf = _tf_source(topic)
    if tf is not None:
        return _export_tf(log, tf, out, fmt, time)
    series = log.read(topic, time=time)
    if fmt == "tum":
        position = getattr(series, "position", None)
        orientation = getattr(series, "orientation", None)
        if position is None or orientation is None:
            raise TopicError(
                f"topic {topic} is {series.msgtype}; TUM needs poses (Odometry, PoseStamped, "
                "PoseWithCovarianceStamped)",
                path=log.path,
            )

        def write_trajectory() -> dict:
            with atomic_path(out) as tmp:
                write_tum(tmp, series.t_ns, position, orientation)
            return {"out": str(out), "format": fmt, "rows": len(series), "time_source": series.time_source}

        return write_trajectory
    columns = series.columns()

    def write() -> dict:
        with atomic_path(out) as tmp:
            write_table(columns, tmp, fmt)
        return {
            "out": str(out),
            "format": fmt,
            "rows": len(series),
            "columns": list(columns),
            "time_source": series.time_source,
        }

    return write


def write_table(columns: dict[str, np.ndarray], path: Path, fmt: str) -> None:
    """Columns as Parquet or CSV, through pyarrow (its CSV writer is C++: no Python per row). Ragged
    columns (one list per row) go through pandas for CSV, which writes each list as text."""
    import pyarrow as pa

    table = arrow_table(columns)  # (pa.table would import pandas first)
    if fmt == "parquet":
        import pyarrow.parquet as pq

        # pyarrow's dictionary on every column, unlike outputs.write_parquet (text only): logged messages
        # repeat their covariances, which a dictionary holds smaller (/odom of the export benchmark:
        # 6.5 MB with it, 8.2 MB without), where a filter's estimates are all distinct
        pq.write_table(table, path)
    elif any(pa.types.is_nested(f.type) for f in table.schema):
        table.to_pandas().to_csv(path, index=False)
    else:
        import pyarrow.csv as pacsv

        header = ",".join(f'"{n}"' if any(c in n for c in ',"\n') else n for n in table.column_names)
        with open(path, "wb") as f:  # pyarrow quotes every header name; write the header as pandas does
            f.write(header.encode() + b"\n")
            pacsv.write_csv(table, f, pacsv.WriteOptions(include_header=False, quoting_style="needed"))


def _export_tf(log, tf: tuple[str, str, str], out: Path, fmt: str, time: str) -> Callable[[], dict]:
    """A TF chain ``TOPIC:PARENT.CHILD`` as a trajectory: the child's pose in the parent frame at the
    stamps of the chain's densest dynamic transform."""
    from ddr_replay.pipeline.evaluating import tf_chain

    topic, parent, child = tf
    t_ns, trans, rot = tf_chain(log, topic, parent, child, time=time)
    columns = {
        "t_ns": t_ns,
        "frame_id": np.full(t_ns.size, parent, dtype=object),
        "child_frame_id": np.full(t_ns.size, child, dtype=object),
        **dict(zip(("x", "y", "z"), trans.T, strict=True)),
        **dict(zip(("qx", "qy", "qz", "qw"), rot.T, strict=True)),
    }

    def write() -> dict:
        with atomic_path(out) as tmp:
            if fmt == "tum":
                write_tum(tmp, t_ns, trans, rot)
            else:
                write_table(columns, tmp, fmt)
        return {"out": str(out), "format": fmt, "rows": int(t_ns.size), "time_source": time, "columns": list(columns)}

    return write


def _format_from_suffix(out: Path) -> str:
    suffix = out.suffix.lower().lstrip(".")
    if suffix in EXPORT_FORMATS:
        return suffix
    if suffix in ("txt", "tum"):
        return "tum"
    return "csv"
