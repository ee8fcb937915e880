"""Messages as spans of a few buffers (the chunks a storage read), not one bytes object each.

A bulk read of 100k messages as a list of bytes costs a slice per message, and the decoder then joins
them again into one block; here a message is (buffer, start, length) in numpy arrays, so splitting by
topic, sorting by time and gathering a block of equal-length messages are array operations. Items
read one by one (``data[i]``, iteration) are ``bytes``, as from a list.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from typing import overload

import numpy as np


class PackedData(Sequence[bytes]):
    """Message ``i`` is ``buffers[which[i]][starts[i] : starts[i] + lengths[i]]``."""

    __slots__ = ("buffers", "lengths", "starts", "which")

    def __init__(self, buffers: list[np.ndarray], which: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> None:
        self.buffers = buffers  # 1-D uint8 arrays
        self.which = which
        self.starts = starts
        self.lengths = lengths

    def __len__(self) -> int:
        return int(self.starts.size)

    @overload
    def __getitem__(self, i: int) -> bytes: ...
    @overload
    def __getitem__(self, i: slice) -> PackedData: ...
    def __getitem__(self, i: int | slice) -> bytes | PackedData:
        if isinstance(i, slice):
            return self.take(np.arange(len(self))[i])
        start = int(self.starts[i])
        return self.buffers[int(self.which[i])][start : start + int(self.lengths[i])].tobytes()

    def __iter__(self) -> Iterator[bytes]:
        views = [b.data for b in self.buffers]  # (a memoryview slice is the cheapest copy out)
        for b, s, n in zip(self.which.tolist(), self.starts.tolist(), self.lengths.tolist(), strict=True):
            yield views[b][s : s + n].tobytes()

    def take(self, rows: np.ndarray) -> PackedData:
        """The messages at ``rows`` (integer indices, in that order); the buffers are shared."""
        return PackedData(self.buffers, self.which[rows], self.starts[rows], self.lengths[rows])

    def gather(self, rows: np.ndarray, offset: int, width: int) -> np.ndarray:
        """Bytes ``offset`` to ``offset + width`` of the messages at ``rows`` (each at least that long)
        as one ``(len(rows), width)`` uint8 array: one copy, gathered buffer by buffer through a
        window of every ``width`` bytes of the buffer."""
        which, starts = self.which[rows], self.starts[rows] + offset
        out = np.empty((rows.size, width), np.uint8)
        if rows.size == 0 or width == 0:
            return out
        # Messages in log-time order come chunk after chunk: each buffer's rows are one run.
        order = None if np.all(which[1:] >= which[:-1]) else np.argsort(which, kind="stable")
        if order is not None:
            which, starts = which[order], starts[order]
        edges = [0, *(np.flatnonzero(which[1:] != which[:-1]) + 1).tolist(), rows.size]
        for a, b in itertools.pairwise(edges):
            buffer = self.buffers[int(which[a])]
            window = np.ndarray((buffer.size - width + 1, width), np.uint8, buffer, strides=(1, 1))
            if order is None:
                out[a:b] = window[starts[a:b]]
            else:
                out[order[a:b]] = window[starts[a:b]]
        return out


class PackedBuilder:
    """Collects the messages of buffer after buffer (``add``), then gives them in log-time order."""

    def __init__(self) -> None:
        self._buffers: list[np.ndarray] = []
        self._parts: list[tuple[np.ndarray, ...]] = []  # keys, log times, buffer, starts, lengths

    def add(self, buffer: np.ndarray, keys: np.ndarray, log_ns: np.ndarray, starts: np.ndarray, lengths: np.ndarray):
        """Messages of ``buffer`` in storage order: channel key, log time, start and length of each."""
        if keys.size:
            self._parts.append((keys, log_ns, np.full(keys.size, len(self._buffers), np.int32), starts, lengths))
            self._buffers.append(buffer)

    def result(self) -> tuple[np.ndarray, np.ndarray, PackedData]:
        """(keys, log times, data), stably sorted by log time (ties keep storage order)."""
        if not self._parts:
            empty = np.zeros(0, np.int64)
            return empty, empty, PackedData([], np.zeros(0, np.int32), empty, empty)
        keys, log_ns, which, starts, lengths = (np.concatenate(p) for p in zip(*self._parts, strict=True))
        data = PackedData(self._buffers, which, starts, lengths)
        if np.any(log_ns[1:] < log_ns[:-1]):
            order = np.argsort(log_ns, kind="stable")
            return keys[order], log_ns[order], data.take(order)
        return keys, log_ns, data


def concatenated(parts: Sequence[Sequence[bytes]]) -> Sequence[bytes]:
    """The messages of ``parts`` one after the other: packed when every part is."""
    if not all(isinstance(p, PackedData) for p in parts):
        return [d for p in parts for d in p]
    packed = [p for p in parts if isinstance(p, PackedData)]
    firsts = np.cumsum([0] + [len(p.buffers) for p in packed[:-1]])
    return PackedData(
        [b for p in packed for b in p.buffers],
        np.concatenate([p.which + np.int32(first) for p, first in zip(packed, firsts.tolist(), strict=True)]),
        np.concatenate([p.starts for p in packed]),
        np.concatenate([p.lengths for p in packed]),
    )


def distinct(values: np.ndarray) -> np.ndarray:
    """The sorted distinct values of a 1-D array, as ``np.unique`` gives them (which imports numpy.ma
    on its first call, 7 ms of an export)."""
    s = np.sort(values)
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s
