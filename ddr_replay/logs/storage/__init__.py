"""Storage backends: one per on-disk format, each exposing the same small interface.

A backend lists its ``channels`` (one per topic and type it stores) and returns raw serialized
messages in bulk (``read``), which is what the typed extraction wants: arrays, not a generator of
objects. ``scan`` gives per-channel counts, first/last log time and the first message (to check that
the type decodes) in one pass.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Channel:
    """One stored stream: a topic with one type (a topic with two types has two channels)."""

    key: int  # unique within its storage
    topic: str
    msgtype: str  # normalized: pkg/msg/Name
    definition: str  # the definition stored in the log ('' when none)
    definition_format: str  # "msg", "idl" or ''
    serialization: str  # "cdr", "ros1", or the encoding found (then not decodable)
    count: int | None  # messages stored; None where counting means reading the whole storage


@dataclass
class ChannelStats:
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    first_raw: bytes | None = None


@dataclass
class RawMessages:
    """Messages of some channels in log-time order."""

    keys: np.ndarray  # (n,) int64 channel keys
    log_ns: np.ndarray  # (n,) int64
    data: Sequence[bytes]  # a list, or a storage's chunks as they were read (storage.packed)

    @staticmethod
    def empty() -> RawMessages:
        return RawMessages(np.zeros(0, np.int64), np.zeros(0, np.int64), [])

    def take(self, rows: np.ndarray) -> RawMessages:
        """The messages at ``rows`` (integer indices, in that order)."""
        from ddr_replay.logs.storage.packed import PackedData

        data = self.data.take(rows) if isinstance(self.data, PackedData) else [self.data[j] for j in rows]
        return RawMessages(self.keys[rows], self.log_ns[rows], data)


class Storage(Protocol):
    path: Path
    kind: str  # "sqlite3", "mcap", "rosbag1"
    channels: list[Channel]
    custom_data: dict[str, str]
    salvage_note: str | None  # what --salvage recovered, None when the file was whole

    def scan(self) -> dict[int, ChannelStats]: ...

    def quick_stats(self) -> tuple[int, int | None, int | None]: ...

    def read(self, keys: Collection[int]) -> RawMessages: ...

    # Reads by log-time range, for a pass over a long log in bounded memory. ``can_read_ranges`` is
    # False where a range would cost a scan of the whole file (no chunk or timestamp index).
    @property
    def can_read_ranges(self) -> bool: ...

    def read_range(self, keys: Collection[int], start_ns: int, end_ns: int) -> RawMessages: ...

    def close(self) -> None: ...


def range_of(raw: RawMessages, start_ns: int, end_ns: int) -> RawMessages:
    """The messages of ``raw`` with ``start_ns <= log time < end_ns``."""
    return raw.take(np.flatnonzero((raw.log_ns >= start_ns) & (raw.log_ns < end_ns)))


def sort_by_time(keys: list[int], log_ns: list[int], data: list[bytes]) -> RawMessages:
    """Stable sort by log time (ties keep storage order)."""
    k = np.asarray(keys, dtype=np.int64)
    t = np.asarray(log_ns, dtype=np.int64)
    if t.size and np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind="stable")
        return RawMessages(k[order], t[order], [data[i] for i in order])
    return RawMessages(k, t, data)


class MemoryStorage:
    """Messages already in memory: what ``--salvage`` recovered from a damaged file."""

    def __init__(
        self,
        path: Path,
        kind: str,
        channels: list[Channel],
        messages: list[tuple[int, int, bytes]],
        *,
        salvage_note: str | None,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        self.path = path
        self.kind = kind
        counts: dict[int, int] = {}
        for key, _t, _d in messages:
            counts[key] = counts.get(key, 0) + 1
        self.channels = [
            Channel(c.key, c.topic, c.msgtype, c.definition, c.definition_format, c.serialization, counts.get(c.key, 0))
            for c in channels
        ]
        self._messages = messages
        self.custom_data = custom_data or {}
        self.salvage_note = salvage_note

    def scan(self) -> dict[int, ChannelStats]:
        return stats_of(self.channels, self.read([c.key for c in self.channels]))

    def quick_stats(self) -> tuple[int, int | None, int | None]:
        times = [t for _k, t, _d in self._messages]
        return (len(times), min(times), max(times)) if times else (0, None, None)

    def read(self, keys: Collection[int]) -> RawMessages:
        wanted = set(keys)
        rows = [m for m in self._messages if m[0] in wanted]
        return sort_by_time([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows])

    can_read_ranges = False  # everything is in memory already

    def read_range(self, keys: Collection[int], start_ns: int, end_ns: int) -> RawMessages:
        return range_of(self.read(keys), start_ns, end_ns)

    def close(self) -> None:
        self._messages = []


def collect(messages: Iterable[tuple[int, int, bytes]]) -> RawMessages:
    """(channel key, log time, data) items -> RawMessages in log-time order."""
    keys: list[int] = []
    times: list[int] = []
    data: list[bytes] = []
    for key, t, d in messages:
        keys.append(key)
        times.append(t)
        data.append(d)
    return sort_by_time(keys, times, data)


def stats_of(channels: list[Channel], raw: RawMessages) -> dict[int, ChannelStats]:
    """Per-channel count, first and last log time and first message of time-ordered ``raw``."""
    from ddr_replay.logs.storage.packed import distinct

    stats = {c.key: ChannelStats() for c in channels}
    for key in distinct(raw.keys).tolist():
        rows = np.flatnonzero(raw.keys == key)
        st = stats[key]
        st.count = int(rows.size)
        st.first_ns, st.last_ns = int(raw.log_ns[rows[0]]), int(raw.log_ns[rows[-1]])
        st.first_raw = bytes(raw.data[int(rows[0])])
    return stats


# a record whose length field exceeds what can be allocated: damage, not the machine's fault
LENGTH_TOO_BIG = "a record's length field asks for more memory than there is"


def salvage_note(recovered: int, damage: list[str], expected: int | None = None) -> str:
    """What --salvage says of one file: how many messages it recovered, of how many when the file's
    index or statistics still tell, and the damage met (never "no damage" when messages are missing)."""
    of = f" of {expected}" if expected is not None and expected != recovered else ""
    note = f"recovered {recovered}{of} messages"
    if damage:
        return note + " around the damage (" + "; ".join(damage) + ")"
    if expected is not None and recovered < expected:
        return note + f" ({expected - recovered} lost to damage the reader could not place)"
    return note + " (no damage met)"
