"""rosbag2 sqlite3 storage (``.db3``), read with the standard library's sqlite3.

Opened read-only and ``immutable`` so that nothing (not even a ``-shm`` file) is written beside the
input. A non-empty ``-wal`` file holds writes the recorder never checkpointed (it crashed or was killed);
immutable mode would ignore them, so then a private copy of the database and its WAL is read instead.
Topics come from the storage's own ``topics`` table, never from metadata.yaml's order (quirk 1).
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Collection, Sequence
from pathlib import Path
from urllib.parse import quote

from ddr_replay.errors import LogDamagedError, LogError
from ddr_replay.logs.storage import Channel, ChannelStats, MemoryStorage, RawMessages, salvage_note, sort_by_time
from ddr_replay.logs.typesys import normalize_msgtype

_FORMATS = {"ros2msg": "msg", "ros2idl": "idl"}


def _connect(path: Path) -> tuple[sqlite3.Connection, tempfile.TemporaryDirectory | None]:
    wal = path.with_name(path.name + "-wal")
    tmp = None
    if wal.exists() and wal.stat().st_size > 0:
        tmp = tempfile.TemporaryDirectory(prefix="ddr-replay-")
        copy = Path(tmp.name) / path.name
        shutil.copyfile(path, copy)
        shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
        uri = f"file:{quote(str(copy))}?mode=ro"
    else:
        uri = f"file:{quote(str(path))}?mode=ro&immutable=1"
    return sqlite3.connect(uri, uri=True, check_same_thread=False), tmp


def _damaged(path: Path, err: Exception | str) -> LogDamagedError:
    return LogDamagedError(
        f"sqlite3 storage is damaged or truncated ({err}); `salvage` reads the messages before the damage",
        path=path,
    )


# rows whose timestamp holds another SQLite type than rosbag2 writes (sqlite's columns are not typed):
# counted by SQL through rosbag2's covering index on timestamp; the data's type is checked per row
# as the rows are read (typeof(data) would read every row of the table)
_MALFORMED = "(typeof(timestamp) != 'integer')"


def _well_typed(timestamp, data) -> bool:
    """A messages row as rosbag2 writes it: an integer timestamp, a blob of data."""
    return type(timestamp) is int and type(data) is bytes


def _malformed(path: Path, n: int | None = None) -> LogDamagedError:
    many = f"{n} messages" if n else "messages"
    return _damaged(path, f"{many} whose timestamp is not an integer or whose data is not a blob")


def _check_length(path: Path) -> None:
    """A file shorter than the pages its header declares was cut short (copy, disk full, crash).

    SQLite itself may not notice until a query reaches a missing page, and a COUNT can even succeed,
    so the check is made up front. (With a non-empty WAL the header may lag behind; skip then.)
    """
    wal = path.with_name(path.name + "-wal")
    if wal.exists() and wal.stat().st_size > 0:
        return
    with path.open("rb") as f:
        header = f.read(100)
    if len(header) < 100:
        raise _damaged(path, "file shorter than its header")
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    valid = header[92:96] == header[24:28]  # the page count is trustworthy only then
    size = path.stat().st_size
    if valid and pages and size < pages * page_size:
        raise _damaged(path, f"truncated: the header declares {pages * page_size} bytes, the file holds {size}")


class Sqlite3Storage:
    kind = "sqlite3"

    def __init__(self, path: Path) -> None:
        self.path = path
        self.salvage_note: str | None = None
        _check_length(path)
        try:
            self._db, self._tmp = _connect(path)
            self.channels = _read_channels(self._db, path)
            self.custom_data = _read_custom_data(self._db)
        except sqlite3.DatabaseError as err:
            raise _damaged(path, err) from None

    def scan(self) -> dict[int, ChannelStats]:
        stats = {c.key: ChannelStats(count=0) for c in self.channels}
        try:
            rows = self._db.execute(
                f"SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp), SUM({_MALFORMED}) FROM messages "
                "GROUP BY topic_id"
            ).fetchall()
            bad = sum(int(r[4] or 0) for r in rows)
            if bad:
                raise _malformed(self.path, bad)
            for key, count, first, last, _bad in rows:
                if key not in stats:
                    continue
                (raw,) = self._db.execute(
                    "SELECT data FROM messages WHERE topic_id = ? ORDER BY timestamp, id LIMIT 1", (key,)
                ).fetchone()
                if type(raw) is not bytes:  # (the others' data are checked as they are read)
                    raise _malformed(self.path)
                stats[key] = ChannelStats(count=count, first_ns=first, last_ns=last, first_raw=raw)
        except sqlite3.DatabaseError as err:
            raise _damaged(self.path, err) from None
        return stats

    def quick_stats(self) -> tuple[int, int | None, int | None]:
        """(messages, first and last log time) by SQL, without reading any message."""
        try:
            n, first, last, bad = self._db.execute(
                f"SELECT COUNT(*), MIN(timestamp), MAX(timestamp), SUM({_MALFORMED}) FROM messages"
            ).fetchone()
        except sqlite3.DatabaseError as err:
            raise _damaged(self.path, err) from None
        if bad:
            raise _malformed(self.path, int(bad))
        return int(n), first, last

    def read(self, keys: Collection[int]) -> RawMessages:
        return self._select(keys)

    @property
    def can_read_ranges(self) -> bool:
        """Only with an index that starts with the timestamp (rosbag2 creates one): without it each
        range would scan the whole table."""
        if not hasattr(self, "_ranges"):
            try:
                (n,) = self._db.execute(
                    "SELECT COUNT(*) FROM pragma_index_list('messages') AS l, pragma_index_info(l.name) AS i "
                    "WHERE i.seqno = 0 AND i.name = 'timestamp'"
                ).fetchone()
                self._ranges = n > 0
            except sqlite3.DatabaseError:
                self._ranges = False
        return self._ranges

    def read_range(self, keys: Collection[int], start_ns: int, end_ns: int) -> RawMessages:
        return self._select(keys, "timestamp >= ? AND timestamp < ? AND ", [start_ns, end_ns])

    def _select(self, keys: Collection[int], where: str = "", params: Sequence[int] = ()) -> RawMessages:
        ids = sorted(set(keys))
        if not ids:
            return RawMessages.empty()
        marks = ",".join("?" * len(ids))
        try:
            # Storage order, then a stable sort by time in numpy: 6x faster than ORDER BY timestamp,
            # which makes SQLite sort the blobs in a temporary b-tree. Ties keep storage (id) order.
            rows = self._db.execute(
                f"SELECT topic_id, timestamp, data FROM messages WHERE {where}topic_id IN ({marks}) ORDER BY id",
                [*params, *ids],
            ).fetchall()
        except sqlite3.DatabaseError as err:
            raise _damaged(self.path, err) from None
        if not rows:
            return RawMessages.empty()
        k, t, data = zip(*rows, strict=True)
        bad = sum(not _well_typed(v, d) for v, d in zip(t, data, strict=True))
        if bad:
            raise _malformed(self.path, bad)
        return sort_by_time(list(k), list(t), list(data))

    def close(self) -> None:
        self._db.close()
        if self._tmp is not None:
            self._tmp.cleanup()


def _read_channels(db: sqlite3.Connection, path: Path) -> list[Channel]:
    """Channels of the topics table; counts are left to ``scan`` (counting reads the whole file)."""
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if not {"topics", "messages"} <= tables:
        raise LogError("not a rosbag2 sqlite3 storage (no topics/messages tables)", path=path)
    columns = {r[1] for r in db.execute("PRAGMA table_info(topics)")}
    fmt_col = "serialization_format" if "serialization_format" in columns else "'cdr'"
    definitions: dict[str, tuple[str, str]] = {}
    if "message_definitions" in tables:
        for name, encoding, text in db.execute(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions ORDER BY id"
        ):
            if text:
                definitions.setdefault(normalize_msgtype(name), (text, _FORMATS.get(encoding, "")))
    channels = []
    for key, name, msgtype, serialization in db.execute(
        f"SELECT id, name, type, {fmt_col} FROM topics ORDER BY id"  # column name, not input
    ):
        msgtype = normalize_msgtype(msgtype)
        text, fmt = definitions.get(msgtype, ("", ""))
        channels.append(Channel(key, name, msgtype, text, fmt, serialization or "cdr", None))
    return channels


def _read_custom_data(db: sqlite3.Connection) -> dict[str, str]:
    """custom_data of the metadata copy that newer rosbag2 versions keep inside the database."""
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if "metadata" not in tables:
        return {}
    row = db.execute("SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1").fetchone()
    if not row or not row[0]:
        return {}
    from ddr_replay.errors import ConfigError
    from ddr_replay.logs.rosbag2 import custom_data_of
    from ddr_replay.yamlio import load_yaml

    try:
        meta = load_yaml(str(row[0]), where="the metadata inside the database")
    except ConfigError:
        return {}
    info = meta.get("rosbag2_bagfile_information", meta) if isinstance(meta, dict) else {}
    return custom_data_of(info.get("custom_data") if isinstance(info, dict) else None)


def _repaired_copy(path: Path, tmpdir: Path, cut: list[str]) -> Path:
    """A copy cut to whole pages, its header's page count set to what is there: SQLite then reads
    the pages that exist instead of refusing the whole file. ``cut`` gets what was missing."""
    data = bytearray(path.read_bytes())
    if len(data) < 100 or not data.startswith(b"SQLite format 3\x00"):
        raise LogDamagedError("sqlite3 storage is damaged beyond salvage (no valid header)", path=path)
    page_size = int.from_bytes(data[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = len(data) // page_size
    if pages == 0:  # the header, and not one whole page after it
        raise LogDamagedError("sqlite3 storage is damaged beyond salvage (not one whole page)", path=path)
    declared = int.from_bytes(data[28:32], "big")
    if declared > pages or len(data) % page_size:
        cut.append(f"file cut short: {pages} whole pages of {max(declared, pages + 1)}")
    del data[pages * page_size :]
    data[28:32] = pages.to_bytes(4, "big")
    data[18] = data[19] = 1  # legacy (rollback) journal: the copy's WAL, if any, was folded in by sqlite
    copy = tmpdir / path.name
    copy.write_bytes(bytes(data))
    return copy


def salvage_sqlite3(path: Path) -> MemoryStorage:
    """Rows readable before the damage, in storage (id) order."""
    tmp = tempfile.TemporaryDirectory(prefix="ddr-replay-")
    try:
        damage: list[str] = []
        copy = _repaired_copy(path, Path(tmp.name), damage)
        db = sqlite3.connect(f"file:{quote(str(copy))}?mode=ro", uri=True)
        try:
            channels = _read_channels(db, path)
        except sqlite3.DatabaseError as err:
            raise LogDamagedError(
                f"sqlite3 storage is damaged beyond salvage: topics unreadable ({err})", path=path
            ) from None
        messages: list[tuple[int, int, bytes]] = []
        error = None
        malformed = 0
        try:
            for key, t, data in db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
                if not _well_typed(t, data):
                    malformed += 1
                    continue
                messages.append((key, t, data))
        except sqlite3.DatabaseError as err:
            error = err
        custom = _safe_custom(db)
        db.close()
        if malformed:
            damage.append(f"{malformed} messages left out: timestamp not an integer or data not a blob")
        note = salvage_note(len(messages), damage + ([str(error)] if error else []))
        return MemoryStorage(path, "sqlite3", channels, messages, salvage_note=note, custom_data=custom)
    finally:
        tmp.cleanup()


def _safe_custom(db: sqlite3.Connection) -> dict[str, str]:
    try:
        return _read_custom_data(db)
    except sqlite3.DatabaseError:
        return {}
