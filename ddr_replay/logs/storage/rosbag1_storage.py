"""ROS 1 bags (format 2.0), read with rosbags; salvaged with a sequential record scanner.

rosbags needs the index at the end of the file, which a bag cut short (recorder killed, disk full,
interrupted copy) does not have. The scanner walks the records from the start instead and keeps every
message of every chunk that is complete.
"""

from __future__ import annotations

import bz2
import dataclasses
import struct
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ddr_replay.errors import LogDamagedError
from ddr_replay.logs.storage import (
    LENGTH_TOO_BIG,
    Channel,
    ChannelStats,
    MemoryStorage,
    RawMessages,
    collect,
    range_of,
    salvage_note,
    stats_of,
)
from ddr_replay.logs.typesys import normalize_msgtype

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG_DATA, OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7


def _damaged(path: Path, what: str) -> LogDamagedError:
    return LogDamagedError(
        f"ROS 1 bag is damaged or truncated ({what}); `salvage` reads the messages before the damage",
        path=path,
    )


@dataclasses.dataclass(frozen=True)
class _Chunk:
    """One chunk: where its data is, how it is compressed, and its messages per connection."""

    pos: int
    datapos: int
    datasize: int
    decompress: Callable[[bytes], bytes]
    counts: dict[int, int]


@dataclasses.dataclass(frozen=True)
class _Index:
    """What opening a bag gives: its connections, chunks and time range (rosbags' ``Reader`` terms)."""

    channels: list[Channel]
    chunks: list[_Chunk]
    start_ns: int
    end_ns: int  # one past the last message, as rosbags' end_time


class Rosbag1Storage:
    kind = "rosbag1"

    def __init__(self, path: Path) -> None:
        self.path = path
        self.salvage_note: str | None = None
        self.custom_data: dict[str, str] = {}
        self._reader: Any = None  # rosbags' Reader, for what the quick index does not take
        index = None
        try:
            self._bio: BinaryIO = path.open("rb")
        except OSError:
            pass  # (rosbags' reader words it)
        else:
            try:
                index = _quick_index(self._bio)
            except Exception:  # anything unusual: rosbags' reader judges it (and words its errors)
                index = None
            if index is None:
                self._bio.close()
        if index is None:
            index = self._rosbags_index(path)
        self.channels = index.channels
        self._chunks = index.chunks
        self._range = (index.start_ns, index.end_ns)
        self._conns = {c.key: c for c in self.channels}

    def _rosbags_index(self, path: Path) -> _Index:
        from rosbags.rosbag1 import Reader, ReaderError

        self._reader = reader = Reader(path)
        try:
            reader.open()
        except ReaderError as err:
            raise _damaged(path, str(err).rstrip(".")) from None
        except (OSError, ValueError, IndexError, KeyError, TypeError, struct.error) as err:
            raise _damaged(path, f"{type(err).__name__}: {err}") from None
        except MemoryError:  # a length field read as the size of a buffer
            raise _damaged(path, LENGTH_TOO_BIG) from None
        assert reader.bio is not None
        self._bio = reader.bio
        channels = [
            Channel(
                c.id,
                c.topic,
                normalize_msgtype(c.msgtype),
                c.msgdef.data,
                "msg" if c.msgdef.data else "",
                "ros1",
                c.msgcount,
            )
            for c in reader.connections
        ]
        chunks = [
            _Chunk(info.pos, c.datapos, c.datasize, c.decompressor, dict(info.connection_counts))
            for info in reader.chunk_infos
            for c in (reader.chunks[info.pos],)
        ]
        n = int(reader.message_count)
        return _Index(channels, chunks, int(reader.start_time) if n else 0, int(reader.end_time) if n else 0)

    def _iterate(self, keys: Collection[int]):
        from rosbags.rosbag1 import ReaderError

        assert self._reader is not None  # (a bag without chunks: opened by rosbags)
        by_id = {c.id: c for c in self._reader.connections}
        conns = [by_id[k] for k in keys if k in by_id]
        if not conns:
            return
        try:
            yield from self._reader.messages(connections=conns)
        except ReaderError as err:
            raise _damaged(self.path, str(err).rstrip(".")) from None
        except (OSError, ValueError, IndexError, TypeError, struct.error) as err:
            raise _damaged(self.path, f"{type(err).__name__}: {err}") from None
        except MemoryError:  # a length field read as the size of a buffer
            raise _damaged(self.path, LENGTH_TOO_BIG) from None

    def scan(self) -> dict[int, ChannelStats]:
        return stats_of(self.channels, self.read(list(self._conns)))

    def quick_stats(self) -> tuple[int, int | None, int | None]:
        """(messages, first and last log time) from the bag's index."""
        n = sum(c.count or 0 for c in self.channels)
        return (n, self._range[0], self._range[1] - 1) if n else (0, None, None)

    def read(self, keys: Collection[int]) -> RawMessages:
        """The messages of ``keys``, chunk by chunk: each chunk that holds one is decompressed once and
        its records parsed straight from the bytes (rosbags' reader seeks and parses a header object
        per message, and decompresses a chunk again each time its messages interleave with another's).
        The order is rosbags': log time, then the order of ``keys``, then the order in the bag."""
        order = [k for k in dict.fromkeys(keys) if k in self._conns]
        if not order:
            return RawMessages.empty()
        if not self._chunks:  # (a bag without chunks: rosbags' reader)
            return collect((conn.id, t, data) for conn, t, data in self._iterate(order))
        wanted = set(order)
        k: list[int] = []
        t: list[int] = []
        d: list[bytes] = []
        bio = self._bio
        for chunk in self._chunks:
            if not any(chunk.counts.get(c, 0) for c in wanted):
                continue
            try:
                bio.seek(chunk.datapos)
                raw = chunk.decompress(bio.read(chunk.datasize))
            except Exception as err:  # the codecs' own errors (bz2, lz4): damaged data
                raise _damaged(self.path, f"a chunk at byte {chunk.pos} does not decompress ({err})") from None
            try:
                _message_records(raw, wanted, k, t, d)
            except (_Truncated, struct.error, ValueError, KeyError) as err:
                raise _damaged(self.path, f"a chunk at byte {chunk.pos}: {err}") from None
        keys_a = np.asarray(k, np.int64)
        times = np.asarray(t, np.int64)
        rank = np.zeros(max(order) + 1, np.int64)
        rank[order] = np.arange(len(order))
        rows = np.lexsort((rank[keys_a], times))  # stable: the bag's order among equals
        if np.array_equal(rows, np.arange(rows.size)):
            return RawMessages(keys_a, times, d)
        return RawMessages(keys_a[rows], times[rows], [d[j] for j in rows.tolist()])

    can_read_ranges = False  # (rosbags' reader has no range reads; each would scan the bag)

    def read_range(self, keys: Collection[int], start_ns: int, end_ns: int) -> RawMessages:
        return range_of(self.read(keys), start_ns, end_ns)

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
        else:
            self._bio.close()


class _Truncated(Exception):  # noqa: N818 - a signal to stop reading, not an error
    pass


def _fields(header: bytes) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    pos = 0
    while pos < len(header):
        if pos + 4 > len(header):
            raise _Truncated("header field length cut")
        (n,) = struct.unpack_from("<I", header, pos)
        pos += 4
        if pos + n > len(header):
            raise _Truncated("header field cut")
        name, _, value = header[pos : pos + n].partition(b"=")
        out[name.decode("ascii", errors="replace")] = value
        pos += n
    return out


_U32 = struct.Struct("<I").unpack_from
_U64 = struct.Struct("<Q").unpack_from
_TIME = struct.Struct("<II").unpack_from


def _lz4(data: bytes) -> bytes:
    from lz4.frame import decompress

    return decompress(data)


_CODECS: dict[bytes, Callable[[bytes], bytes]] = {b"none": bytes, b"bz2": bz2.decompress, b"lz4": _lz4}


def _header(bio: BinaryIO) -> tuple[dict[str, bytes], int]:
    """The fields of the record header at the file position, and the length of its data (the
    position is then at the data)."""
    (hlen,) = _U32(bio.read(4))
    fields = _fields(bio.read(hlen))
    (dlen,) = _U32(bio.read(4))
    return fields, dlen


def _quick_index(bio: BinaryIO) -> _Index | None:
    """The bag's connections and chunks from its header, the index records at ``index_pos`` and each
    chunk's own header, as rosbags' ``Reader.open`` has them, without the per-message index records
    (rosbags parses one per message; the chunks' records are parsed when read instead). None, or an
    exception, for anything but a plain indexed bag with chunks: rosbags' reader judges those."""
    if bio.read(len(MAGIC)) != MAGIC:
        return None
    fields, _dlen = _header(bio)
    if fields.get("op") != bytes([OP_BAG_HEADER]) or fields.get("encryptor"):
        return None
    (index_pos,) = _U64(fields["index_pos"])
    (conn_count,) = _U32(fields["conn_count"])
    (chunk_count,) = _U32(fields["chunk_count"])
    if index_pos == 0 or chunk_count == 0:
        return None
    bio.seek(index_pos)
    tail = bio.read()
    channels: dict[int, Channel] = {}
    infos: list[tuple[int, int, int, dict[int, int]]] = []
    for rec_fields, data in _records(tail):
        op = rec_fields.get("op", b"\0")[0]
        if op == OP_CONNECTION and len(channels) < conn_count:
            (conn,) = _U32(rec_fields["conn"])
            header = _fields(data)
            msgdef = header["message_definition"].decode()
            if "md5sum" not in header:  # (rosbags requires it)
                return None
            channels[conn] = Channel(
                conn,
                _normalize_topic(rec_fields["topic"].decode()),
                normalize_msgtype(header["type"].decode()),
                msgdef,
                "msg" if msgdef else "",
                "ros1",
                0,
            )
        elif op == OP_CHUNK_INFO and len(infos) < chunk_count:
            if _U32(rec_fields["ver"])[0] != 1:
                return None
            (count,) = _U32(rec_fields["count"])
            sec, nsec = _TIME(rec_fields["start_time"])
            esec, ensec = _TIME(rec_fields["end_time"])
            counts = {c: n for c, n in struct.iter_unpack("<II", data[: 8 * count])}
            start, end = (sec * 1_000_000_000 + nsec, esec * 1_000_000_000 + ensec + 1) if count else (2**63 - 1, 0)
            infos.append((_U64(rec_fields["chunk_pos"])[0], start, end, counts))
        else:
            return None
    if len(channels) != conn_count or len(infos) != chunk_count:
        return None
    chunks = []
    for pos, _s, _e, counts in infos:
        bio.seek(pos)
        fields, size = _header(bio)
        if fields.get("op") != bytes([OP_CHUNK]) or fields.get("compression") not in _CODECS:
            return None
        chunks.append(_Chunk(pos, bio.tell(), size, _CODECS[fields["compression"]], counts))
    totals = dict.fromkeys(channels, 0)
    for _p, _s, _e, counts in infos:
        for conn, n in counts.items():
            totals[conn] += n  # (a connection the index does not list: KeyError, rosbags judges)
    listed = [dataclasses.replace(c, count=totals[k]) for k, c in channels.items()]
    return _Index(listed, chunks, min(i[1] for i in infos), max(i[2] for i in infos))


def _normalize_topic(name: str) -> str:
    """rosbags' topic normalisation: one leading slash kept, empty parts dropped."""
    return f"{'/' * (name[0] == '/')}{'/'.join(x for x in name.split('/') if x)}"


# A message data record's header as rosbags and as ROS's recorder write it (op, conn, time in either
# order): the whole record head, names and lengths included, in one unpack; other headers take the
# general walk.
_MSG_HEAD = struct.Struct("<I8s9sI9sIII")
_MSG_HEAD_ROS = struct.Struct("<I9sII9sI8sI")
_OP_FIELD = b"\x04\x00\x00\x00op=\x02"
_CONN_NAME = b"\x09\x00\x00\x00conn="
_TIME_NAME = b"\x0d\x00\x00\x00time="


def _message_records(raw: bytes, wanted: set[int], keys: list[int], times: list[int], data: list[bytes]) -> None:
    """The message data records of a decompressed chunk whose connection is ``wanted``, appended in
    the chunk's order (connection records, the chunk's other kind, are passed over)."""
    pos, end = 0, len(raw)
    head, head_ros, size = _MSG_HEAD.unpack_from, _MSG_HEAD_ROS.unpack_from, _MSG_HEAD.size
    while pos < end:
        if pos + size <= end:
            hlen, a, b, conn, c, sec, nsec, dlen = head(raw, pos)
            if hlen != 38 or a != _OP_FIELD or b != _CONN_NAME or c != _TIME_NAME:
                hlen, c, sec, nsec, b, conn, a, dlen = head_ros(raw, pos)
            if hlen == 38 and a == _OP_FIELD and b == _CONN_NAME and c == _TIME_NAME:
                start = pos + size
                if start + dlen > end:
                    raise _Truncated("record data cut")
                if conn in wanted:
                    keys.append(conn)
                    times.append(sec * 1_000_000_000 + nsec)
                    data.append(raw[start : start + dlen])
                pos = start + dlen
                continue
        (hlen,) = _U32(raw, pos)
        field, header_end = pos + 4, pos + 4 + hlen
        op = conn = stamp = None
        while field < header_end:
            (n,) = _U32(raw, field)
            eq = raw.index(b"=", field + 4, field + 4 + n)
            name = raw[field + 4 : eq]
            if name == b"op":
                op = raw[eq + 1]
            elif name == b"conn":
                (conn,) = _U32(raw, eq + 1)
            elif name == b"time":
                sec, nsec = _TIME(raw, eq + 1)
                stamp = sec * 1_000_000_000 + nsec
            field += 4 + n
        if field != header_end:
            raise _Truncated("record header overruns its length")
        (dlen,) = _U32(raw, header_end)
        start = header_end + 4
        if start + dlen > end:
            raise _Truncated("record data cut")
        if op == OP_MSG_DATA:
            if conn is None or stamp is None:
                raise _Truncated("message record without conn or time")
            if conn in wanted:
                keys.append(conn)
                times.append(stamp)
                data.append(raw[start : start + dlen])
        pos = start + dlen


def _records(buf: bytes, start: int = 0, *, partial_last: bool = False):
    """(fields, data) of each record in ``buf``; stops with ``_Truncated`` at the first incomplete one,
    or, with ``partial_last``, yields the data that is there of a last record cut short (then stops)."""
    pos = start
    while pos < len(buf):
        if pos + 4 > len(buf):
            raise _Truncated("record header length cut")
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if pos + 4 + hlen + 4 > len(buf):
            raise _Truncated("record header cut")
        fields = _fields(buf[pos + 4 : pos + 4 + hlen])
        pos += 4 + hlen
        (dlen,) = struct.unpack_from("<I", buf, pos)
        pos += 4
        if pos + dlen > len(buf):
            if partial_last:
                yield fields, buf[pos:]
            raise _Truncated("record data cut")
        yield fields, buf[pos : pos + dlen]
        pos += dlen


def _decompress(compression: bytes, data: bytes, *, partial: bool = False) -> bytes:
    """Chunk payload; a ``partial`` (cut) one gives what decompresses before the cut."""
    if compression == b"none":
        return data
    if compression == b"bz2":
        if partial:
            try:
                return bz2.BZ2Decompressor().decompress(data)
            except (OSError, EOFError):
                return b""
        return bz2.decompress(data)
    if compression == b"lz4":
        from lz4.frame import LZ4FrameDecompressor, decompress

        if partial:
            try:
                return LZ4FrameDecompressor().decompress(data)
            except RuntimeError:
                return b""
        return decompress(data)
    raise _Truncated(f"unknown chunk compression {compression!r}")


def salvage_rosbag1(path: Path) -> MemoryStorage:
    """Every message of complete records, and those of a chunk cut short that still decode; a chunk
    that does not decompress is passed over (and said), the walk goes on to the next one."""
    buf = path.read_bytes()
    if not buf.startswith(MAGIC):
        raise LogDamagedError("not a ROS 1 bag 2.0 (bad magic); nothing to salvage", path=path)
    channels: dict[int, Channel] = {}
    messages: list[tuple[int, int, bytes]] = []
    error = None
    damage: list[str] = []
    indexed = [0]  # messages the chunk-info records count (the index at the end, when it is there)

    def take(fields: dict[str, bytes], data: bytes) -> None:
        op = fields.get("op", b"\0")[0]
        if op == OP_CONNECTION:
            (conn,) = struct.unpack("<I", fields["conn"])
            header = _fields(data)
            msgtype = normalize_msgtype(header.get("type", b"").decode())
            channels.setdefault(
                conn,
                Channel(
                    conn,
                    fields["topic"].decode(),
                    msgtype,
                    header.get("message_definition", b"").decode("utf-8", errors="replace"),
                    "msg",
                    "ros1",
                    0,
                ),
            )
        elif op == OP_MSG_DATA:
            (conn,) = struct.unpack("<I", fields["conn"])
            sec, nsec = struct.unpack("<II", fields["time"])
            messages.append((conn, sec * 1_000_000_000 + nsec, data))
        elif op == OP_CHUNK_INFO:
            indexed[0] += sum(struct.unpack_from("<I", data, k + 4)[0] for k in range(0, len(data) - 7, 8))

    chunk = 0
    try:
        for fields, data in _records(buf, len(MAGIC), partial_last=True):
            if fields.get("op", b"\0")[0] != OP_CHUNK:
                take(fields, data)
                continue
            chunk += 1
            compression = fields.get("compression", b"none")
            try:
                inner = _decompress(compression, data)
            except (OSError, EOFError, ValueError, RuntimeError) as err:
                inner = _decompress(compression, data, partial=True)  # a chunk cut short, or corrupt
                damage.append(f"chunk {chunk} does not decompress ({type(err).__name__})")
            try:
                for f2, d2 in _records(inner):
                    take(f2, d2)
            except _Truncated:
                if not damage or not damage[-1].startswith(f"chunk {chunk} "):
                    damage.append(f"chunk {chunk} cut short")
    except (_Truncated, struct.error, KeyError, OSError, ValueError, RuntimeError) as err:
        error = f"{type(err).__name__}: {err}" if not isinstance(err, _Truncated) else str(err)
    messages = [m for m in messages if m[0] in channels]
    if not messages and not channels:
        raise LogDamagedError(f"ROS 1 bag is damaged beyond salvage ({error or '; '.join(damage)})", path=path)
    note = salvage_note(len(messages), damage + ([error] if error else []), indexed[0] or None)
    return MemoryStorage(path, "rosbag1", list(channels.values()), messages, salvage_note=note)
