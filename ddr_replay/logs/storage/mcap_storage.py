"""MCAP files: rosbag2's mcap storage and plain MCAP files with ros2msg / ros2idl schemas.

Messages are read with rosbags' MCAP reader (about 3x faster than the mcap package); the mcap package
reads metadata records (where a scenario lives) and files whose profile is not ``ros2``, and salvages
damaged files record by record: a truncated MCAP keeps every message before the damage.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Collection
from pathlib import Path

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
from ddr_replay.logs.storage.packed import PackedBuilder
from ddr_replay.logs.typesys import normalize_msgtype

MAGIC = b"\x89MCAP0\r\n"
SCENARIO_RECORD = "ddr_replay.scenario"  # metadata record {"json": <scenario JSON>} in plain MCAP files
_FORMATS = {"ros2msg": "msg", "ros2idl": "idl", "omgidl": "idl"}
_LAST_NS = 2**63 - 1  # log times are int64 nanoseconds (year 2262); a larger uint64 is damage


def _damaged(path: Path, what: str) -> LogDamagedError:
    return LogDamagedError(
        f"MCAP file is damaged or truncated ({what}); `salvage` reads the messages before the damage",
        path=path,
    )


def _channel(
    key: int, topic: str, schema_name: str, schema_encoding: str, schema_data: str, encoding: str, count: int
) -> Channel:
    serialization = "cdr" if encoding == "cdr" else (encoding or "none")
    return Channel(
        key,
        topic,
        normalize_msgtype(schema_name) if schema_name else "",
        schema_data,
        _FORMATS.get(schema_encoding, ""),
        serialization,
        count,
    )


def _custom_from_metadata(records: dict[str, dict[str, str]]) -> dict[str, str]:
    custom: dict[str, str] = {}
    serialized = records.get("rosbag2", {}).get("serialized_metadata")
    if serialized:
        from ddr_replay.errors import ConfigError
        from ddr_replay.logs.rosbag2 import custom_data_of
        from ddr_replay.yamlio import load_yaml

        try:
            meta = load_yaml(serialized, where="the MCAP's rosbag2 metadata")
            info = meta.get("rosbag2_bagfile_information", meta) if isinstance(meta, dict) else {}
            custom.update(custom_data_of(info.get("custom_data") if isinstance(info, dict) else None))
        except ConfigError:
            pass
    if SCENARIO_RECORD in records and "json" in records[SCENARIO_RECORD]:
        custom[SCENARIO_RECORD] = records[SCENARIO_RECORD]["json"]
    return custom


def _read_metadata_records(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    records: dict[str, dict[str, str]] = {}
    try:
        with path.open("rb") as f:
            for md in make_reader(f).iter_metadata():
                records[md.name] = dict(md.metadata)  # the last record of a name wins (rosbag2 rewrites it)
    except Exception:  # metadata is optional; damage is reported by the message reader
        return {}
    return records


class McapStorage:
    """Fast path: rosbags' reader over an intact MCAP file with the ros2 profile."""

    kind = "mcap"

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2.errors import ReaderError
        from rosbags.rosbag2.storage_mcap import McapReader

        self.path = path
        self.salvage_note: str | None = None
        self._reader = McapReader(path)
        try:
            self._reader.open()
        except ReaderError as err:
            raise _damaged(path, str(err).rstrip(".")) from None
        except (OSError, ValueError, IndexError, KeyError, TypeError) as err:
            raise _damaged(path, f"{type(err).__name__}: {err}") from None
        except MemoryError:  # a length field read as the size of a buffer
            raise _damaged(path, LENGTH_TOO_BIG) from None
        self._conns = {c.id: c for c in self._reader.connections}
        schemas = {s.name: s for s in self._reader.schemas.values()}
        self.channels = []
        for c in self._reader.connections:
            schema = schemas.get(c.msgtype)
            self.channels.append(
                _channel(
                    c.id,
                    c.topic,
                    c.msgtype if c.msgtype != "__schemaless__" else "",
                    schema.encoding if schema else "",
                    schema.data if schema else "",
                    c.ext.serialization_format,  # type: ignore[union-attr]  # MCAP connections are rosbag2's
                    c.msgcount,
                )
            )
        self._parsed: dict = {}  # read_range's last chunks: (offset, channels) -> _read_chunk's arrays
        records = _read_metadata_records(path)
        self.metadata_records = set(records)
        self.custom_data = _custom_from_metadata(records)

    def _iterate(self, keys: Collection[int]):
        from rosbags.rosbag2.errors import ReaderError

        conns = [self._conns[k] for k in keys if k in self._conns]
        if not conns:
            return
        try:
            yield from self._reader.messages(conns)
        except ReaderError as err:
            raise _damaged(self.path, str(err).rstrip(".")) from None
        except (OSError, ValueError, IndexError, TypeError) as err:
            raise _damaged(self.path, f"{type(err).__name__}: {err}") from None
        except MemoryError:  # a length field read as the size of a buffer
            raise _damaged(self.path, LENGTH_TOO_BIG) from None

    def scan(self) -> dict[int, ChannelStats]:
        return stats_of(self.channels, self.read(list(self._conns)))

    def quick_stats(self) -> tuple[int, int | None, int | None]:
        """(messages, first and last log time) from the file's statistics record."""
        st = self._reader.statistics
        if st is None or not st.message_count:
            return 0, None, None
        return int(st.message_count), int(st.start_time), int(st.end_time)

    def read(self, keys: Collection[int]) -> RawMessages:
        wanted = {k for k in keys if k in self._conns}
        if not wanted:
            return RawMessages.empty()
        if not self._reader.chunks:
            return collect((conn.id, ts, data) for conn, ts, data in self._iterate(wanted))
        out = PackedBuilder()
        for chunk in self._reader.chunks:
            # A file written without message indexes has no per-chunk counts: read every chunk.
            if not chunk.channel_count or any(chunk.channel_count.get(c, 0) for c in wanted):
                out.add(*self._read_chunk(chunk, wanted))
        return RawMessages(*out.result())

    @property
    def can_read_ranges(self) -> bool:
        return bool(self._reader.chunks)

    def read_range(self, keys: Collection[int], start_ns: int, end_ns: int) -> RawMessages:
        """Messages with ``start_ns <= log time < end_ns``: only the chunks that overlap the range are
        read, and the last chunks read are kept parsed (a chunk across two ranges is read once)."""
        wanted = frozenset(k for k in keys if k in self._conns)
        if not wanted:
            return RawMessages.empty()
        if not self._reader.chunks:
            return range_of(self.read(wanted), start_ns, end_ns)
        cache = self._parsed
        out = PackedBuilder()
        for chunk in self._reader.chunks:
            if chunk.message_end_time < start_ns or chunk.message_start_time >= end_ns:
                continue
            if chunk.channel_count and not any(chunk.channel_count.get(c, 0) for c in wanted):
                continue
            key = (chunk.chunk_start_offset, wanted)
            if key not in cache:
                if len(cache) >= 4:
                    cache.pop(next(iter(cache)))
                cache[key] = self._read_chunk(chunk, set(wanted))
            buffer, ck, ct, cs, cn = cache[key]
            if chunk.message_start_time >= start_ns and chunk.message_end_time < end_ns:  # all of it
                out.add(buffer, ck, ct, cs, cn)
                del cache[key]  # no other range wants it
                continue
            rows = np.flatnonzero((ct >= start_ns) & (ct < end_ns))
            out.add(buffer, ck[rows], ct[rows], cs[rows], cn[rows])
        return RawMessages(*out.result())

    def _read_chunk(self, chunk, wanted: set[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The messages of ``wanted`` channels in one chunk, in record order: (buffer, channel keys, log
        times, starts and lengths of their data in the buffer). The buffer is the decompressed chunk,
        or only the wanted messages' bytes where they are less than half of it (bounded memory)."""
        from rosbags.rosbag2.errors import ReaderError
        from rosbags.rosbag2.storage_mcap import decompress

        bio = self._reader.bio
        assert bio is not None  # opened in __init__
        try:
            bio.seek(chunk.chunk_start_offset + 9 + 24)
            (crc,) = struct.unpack("<I", bio.read(4))
            bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
            if chunk.compression == "":  # straight into the array the messages will be read from
                left = os.fstat(bio.fileno()).st_size - bio.tell()  # (a damaged size may claim more)
                stored = np.empty(max(0, min(chunk.compressed_size, left)), np.uint8)
                n = bio.readinto(stored.data)  # type: ignore[attr-defined]  # (rosbags opens it buffered)
                decompress(stored.data[:n], "", chunk.uncompressed_size, crc)  # type: ignore[arg-type]  # its checks
                raw = stored[:n]
            else:
                compressed = bio.read(chunk.compressed_size)
                raw = np.frombuffer(decompress(compressed, chunk.compression, chunk.uncompressed_size, crc), np.uint8)
        except (ReaderError, OSError, ValueError, struct.error) as err:
            raise _damaged(self.path, str(err).rstrip(".")) from None
        except Exception as err:  # the codecs' own errors (zstd, lz4): damaged data
            raise _damaged(
                self.path, f"a chunk at byte {chunk.chunk_start_offset} does not decompress ({str(err).rstrip('.')})"
            ) from None
        found = _indexed_messages(raw, self._message_index(chunk))
        keys, times, starts, lengths = found if found is not None else self._walk(raw)
        rows = np.flatnonzero(np.isin(keys, list(wanted)))
        keys, times, starts, lengths = keys[rows], times[rows], starts[rows], lengths[rows]
        total = int(lengths.sum())
        if 2 * total < raw.size:  # keep only the wanted messages' bytes
            offsets = np.cumsum(lengths) - lengths
            spans = np.repeat(starts - offsets, lengths) + np.arange(total)
            raw, starts = raw[spans], offsets
        return raw, keys, times, starts, lengths

    def _walk(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Message records of a chunk, record by record (a chunk the message index does not describe)."""
        buf = raw.tobytes()
        unpack_len, unpack_msg = struct.Struct("<Q").unpack_from, struct.Struct("<HIQ").unpack_from
        keys: list[int] = []
        times: list[int] = []
        starts: list[int] = []
        lengths: list[int] = []
        pos, end = 0, len(buf)
        try:
            while pos < end:
                op = buf[pos]
                (length,) = unpack_len(buf, pos + 1)
                if op == 0x05:
                    cid, _seq, log_time = unpack_msg(buf, pos + 9)
                    keys.append(cid)
                    times.append(log_time)
                    starts.append(pos + 31)
                    lengths.append(max(0, min(length - 22, end - pos - 31)))
                pos += 9 + length
        except struct.error:
            raise _damaged(self.path, "message record cut inside a chunk") from None
        if pos != end:
            raise _damaged(self.path, "chunk records overrun the chunk")
        if times and max(times) > _LAST_NS:
            raise _damaged(self.path, f"a message's log time {max(times)} ns is past {_LAST_NS}")
        return (
            np.asarray(keys, np.int64),
            np.asarray(times, np.int64),
            np.asarray(starts, np.int64),
            np.asarray(lengths, np.int64),
        )

    def _message_index(self, chunk) -> list[np.ndarray] | None:
        """The record offsets the chunk's message index records list, one array per channel; None
        where there are none or they do not parse."""
        if not chunk.message_index_offsets or not chunk.message_index_length:
            return None
        bio = self._reader.bio
        assert bio is not None
        try:
            bio.seek(chunk.chunk_start_offset + chunk.chunk_length)
            region = bio.read(chunk.message_index_length)
        except (OSError, ValueError):
            return None
        offsets: list[np.ndarray] = []
        pos = 0
        while pos < len(region):
            if pos + 15 > len(region) or region[pos] != 0x07:
                return None
            (length,) = struct.unpack_from("<Q", region, pos + 1)
            (size,) = struct.unpack_from("<I", region, pos + 11)
            if size % 16 or 6 + size > length or pos + 9 + length > len(region):
                return None
            entries = np.frombuffer(region, "<u8", size // 8, pos + 15)
            offsets.append(entries[1::2])
            pos += 9 + length
        return offsets

    def close(self) -> None:
        self._reader.close()


def _indexed_messages(
    raw: np.ndarray, index: list[np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """A chunk's message records located by its message index, without walking them: (channel keys,
    log times, starts and lengths of the data) in record order. None unless the records listed and a
    few others between them (schemas and channels, walked here) tile the chunk from its first byte to
    its last, and no other record is a message: then the record by record walk would meet exactly
    these messages, and what it finds is what this gives."""
    if not index:
        return None
    pos = np.sort(np.concatenate(index).astype(np.int64))
    end = raw.size
    if pos.size == 0 or pos[0] < 0 or pos[-1] > end - 31:  # (31: a message record's fixed part)
        return None
    head = np.lib.stride_tricks.sliding_window_view(raw, 31)[pos]  # op, length, channel, sequence, log time
    length = head[:, 1:9].copy().view("<u8")[:, 0]
    if np.any(head[:, 0] != 0x05) or np.any(length < 22) or np.any(length > end):
        return None
    length = length.astype(np.int64)
    ends = pos + 9 + length
    gaps = np.flatnonzero(ends[:-1] != pos[1:])
    if len(gaps) > 64 or np.any(ends[gaps] > pos[gaps + 1]):
        return None
    spans = [(0, int(pos[0]))] + [(int(ends[g]), int(pos[g + 1])) for g in gaps] + [(int(ends[-1]), end)]
    if not all(_no_messages(raw, a, b) for a, b in spans if a != b):
        return None
    times = head[:, 15:23].copy().view("<u8")[:, 0]
    if np.any(times > _LAST_NS):  # (the walk says so)
        return None
    keys = head[:, 9:11].copy().view("<u2")[:, 0].astype(np.int64)
    return keys, times.astype(np.int64), pos + 31, length - 22


def _no_messages(raw: np.ndarray, start: int, stop: int) -> bool:
    """Whether the records from ``start`` end exactly at ``stop`` and none of them is a message."""
    pos = start
    while pos < stop:
        if pos + 9 > raw.size or raw[pos] == 0x05:
            return False
        pos += 9 + int(raw[pos + 1 : pos + 9].view("<u8")[0])
    return pos == stop


def is_ros2_profile(path: Path) -> bool:
    """The header record's profile (``ros2`` for rosbag2 and mcap_ros2 files)."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            return make_reader(f).get_header().profile == "ros2"
    except Exception:
        return True  # let the fast reader report the damage


class _Cut(Exception):  # noqa: N818 - a signal to stop reading, not an error
    pass


def _mcap_records(buf: bytes | memoryview, start: int, *, partial_chunks: bool):
    """(opcode, content) of each record; a last record cut short is yielded as far as it goes when it
    is a chunk (its messages may still be recovered), then ``_Cut`` ends the walk."""
    pos, end = start, len(buf)
    while pos < end:
        if pos + 9 > end:
            raise _Cut("record header cut")
        op = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if pos + 9 + length > end:
            if partial_chunks and op == 0x06:
                yield op, buf[pos + 9 : end]
            raise _Cut("record cut short")
        yield op, buf[pos + 9 : pos + 9 + length]
        pos += 9 + length
        if op == 0x02:  # the footer: only the closing magic follows
            if bytes(buf[pos : pos + len(MAGIC)]) != MAGIC:
                raise _Cut("the closing magic after the footer is missing (file cut short)")
            return
    if partial_chunks:  # the file's own records (a chunk's end with its last record)
        raise _Cut("the file ends without a footer (cut short, or still being recorded)")


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > len(buf):
        raise _Cut("string cut")
    return bytes(buf[pos + 4 : pos + 4 + n]).decode("utf-8", errors="replace"), pos + 4 + n


def _string_map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    stop = pos + n
    out = {}
    while pos < stop:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        out[key] = value
    return out, stop


def _decompress_chunk(compression: str, data: bytes, size: int, crc: int) -> tuple[bytes, str | None]:
    """A chunk's records; for a damaged or cut chunk, what decompresses, and what went wrong."""
    import zlib

    try:
        if compression == "":
            raw = bytes(data)
        elif compression == "zstd":
            raw = _zstd_partial(data)
        elif compression == "lz4":
            from lz4.frame import LZ4FrameDecompressor

            raw = LZ4FrameDecompressor().decompress(bytes(data))
        else:
            return b"", f"unknown chunk compression {compression!r}"
    except Exception as err:  # zstd / lz4 errors on damaged data
        return b"", f"chunk does not decompress ({type(err).__name__})"
    if len(raw) != size:
        return raw, "chunk cut short"
    if crc and zlib.crc32(raw) != crc:
        return raw, "chunk checksum mismatch"
    return raw, None


def _zstd_partial(data: bytes) -> bytes:
    try:
        from compression import zstd  # Python 3.14+
    except ImportError:
        from backports import zstd
    return zstd.ZstdDecompressor().decompress(bytes(data))


def load_mcap_generic(path: Path, *, salvage: bool) -> MemoryStorage:
    """Read an MCAP file record by record: files of any profile, and damaged ones.

    Without ``salvage`` a damaged file is an error; with it, every message before the damage is kept,
    including those of a chunk cut short. Messages of a chunk whose checksum fails are dropped.
    """
    buf = path.read_bytes()
    if not buf.startswith(MAGIC):
        raise LogDamagedError("not an MCAP file (bad magic); nothing to salvage", path=path)
    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[str, int, str]] = {}
    records: dict[str, dict[str, str]] = {}
    messages: list[tuple[int, int, bytes]] = []
    error: str | None = None
    expected: list[int | None] = [None]

    def take(op: int, rec) -> None:
        if op == 0x03:
            (sid,) = struct.unpack_from("<H", rec, 0)
            name, p = _string(rec, 2)
            encoding, p = _string(rec, p)
            (n,) = struct.unpack_from("<I", rec, p)
            schemas[sid] = (name, encoding, bytes(rec[p + 4 : p + 4 + n]).decode("utf-8", errors="replace"))
        elif op == 0x04:
            cid, sid = struct.unpack_from("<HH", rec, 0)
            topic, p = _string(rec, 4)
            encoding, p = _string(rec, p)
            channels[cid] = (topic, sid, encoding)
        elif op == 0x05:
            cid, _seq, log_time = struct.unpack_from("<HIQ", rec, 0)
            if log_time > _LAST_NS:
                raise _Cut(f"a message's log time {log_time} ns is past {_LAST_NS}")
            messages.append((cid, log_time, bytes(rec[22:])))
        elif op == 0x0C:
            name, p = _string(rec, 0)
            records[name], _ = _string_map(rec, p)
        elif op == 0x0B:  # statistics: how many messages the whole file holds
            expected[0] = struct.unpack_from("<Q", rec, 0)[0]

    try:
        for op, rec in _mcap_records(memoryview(buf), len(MAGIC), partial_chunks=True):
            if op != 0x06:
                take(op, rec)
                continue
            _start, _end, size, crc = struct.unpack_from("<QQQI", rec, 0)
            compression, p = _string(rec, 28)
            (n,) = struct.unpack_from("<Q", rec, p)
            raw, problem = _decompress_chunk(compression, rec[p + 8 : p + 8 + n], size, crc)
            if problem == "chunk checksum mismatch":
                raise _Cut(problem)
            for op2, rec2 in _mcap_records(raw, 0, partial_chunks=False):
                take(op2, rec2)
            if problem:
                raise _Cut(problem)
    except (_Cut, struct.error, UnicodeDecodeError) as err:
        error = str(err) if isinstance(err, _Cut) else f"{type(err).__name__}: {err}"
    if error and not salvage:
        raise _damaged(path, error)
    if error and not messages and not channels:
        raise LogDamagedError(f"MCAP file is damaged beyond salvage ({error})", path=path)
    chans = []
    for cid, (topic, sid, encoding) in channels.items():
        name, schema_encoding, data = schemas.get(sid, ("", "", ""))
        chans.append(_channel(cid, topic, name, schema_encoding, data, encoding, 0))
    known = set(channels)
    messages = [m for m in messages if m[0] in known]
    note = salvage_note(len(messages), [error] if error else [], expected[0])
    storage = MemoryStorage(
        path,
        "mcap",
        chans,
        messages,
        salvage_note=note if salvage else None,
        custom_data=_custom_from_metadata(records),
    )
    storage.metadata_records = set(records)  # type: ignore[attr-defined]
    return storage
