"""Decode many serialized messages of one type into columns (field path -> numpy array) at once.

Robot logs repeat one layout: an Odometry topic has the same frame ids, hence the same length and the
same byte offsets, in every message. So the layout is worked out once from a sample message, by
walking the type's definition, and then every message of that length is decoded together with one
numpy structured view, after checking that its length prefixes (strings, sequences) and encapsulation
header equal the sample's. Messages that do not fit (another layout, a big-endian peer) are decoded
one by one with rosbags and flattened to the same paths, so both ways give identical columns.

Paths follow the message: ``pose.pose.position.x``, ``pose.covariance`` (an ``(n, 36)`` array),
``transforms[1].child_frame_id`` for elements of sequences of messages.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ddr_replay.logs.storage.packed import PackedData, distinct
from ddr_replay.logs.typesys import Decoder

_PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("?", 1),
    "byte": ("u1", 1),
    "char": ("u1", 1),
    "int8": ("i1", 1),
    "uint8": ("u1", 1),
    "int16": ("i2", 2),
    "uint16": ("u2", 2),
    "int32": ("i4", 4),
    "uint32": ("u4", 4),
    "int64": ("i8", 8),
    "uint64": ("u8", 8),
    "float32": ("f4", 4),
    "float64": ("f8", 8),
}
BASE, NAME, ARRAY, SEQUENCE = 1, 2, 3, 4  # rosbags' Nodetype values


class _NoPlan(Exception):  # noqa: N818 - a signal to fall back, not an error
    """The sample cannot be laid out (unsupported field type, or the walk disagrees with its length)."""


@dataclass(frozen=True)
class Layout:
    """Byte layout of one message shape."""

    size: int
    numbers: list[tuple[str, int, str, tuple[int, ...]]]  # (path, offset, dtype with byte order, shape)
    strings: list[tuple[str, int, int]]  # (path, offset of the text, length in bytes without NUL)
    prefixes: list[int]  # offsets of the uint32 length prefixes (and the CDR header) to compare
    paths: list[str]  # every field path in message order


@dataclass
class Group:
    """Rows (positions in the input list) that share one set of column paths."""

    rows: np.ndarray
    columns: dict[str, np.ndarray]


class _Walker:
    def __init__(self, typestore, sample: bytes, ros1: bool) -> None:
        self.ts = typestore
        self.buf = sample
        self.ros1 = ros1
        if ros1:
            self.base, self.order = 0, "<"
        else:
            if len(sample) < 4 or sample[0] != 0 or sample[1] not in (0, 1):
                raise _NoPlan("not a plain CDR encapsulation")
            self.base, self.order = 4, ("<" if sample[1] == 1 else ">")
        self.pos = self.base
        self.numbers: list[tuple[str, int, str, tuple[int, ...]]] = []
        self.strings: list[tuple[str, int, int]] = []
        self.prefixes: list[int] = [] if ros1 else [0]
        self.paths: list[str] = []

    def align(self, n: int) -> None:
        if not self.ros1:
            self.pos = self.base + (self.pos - self.base + n - 1) // n * n

    def u32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.buf):
            raise _NoPlan("length prefix past the end")
        value = int.from_bytes(self.buf[self.pos : self.pos + 4], "little" if self.order == "<" else "big")
        self.prefixes.append(self.pos)
        self.pos += 4
        return value

    def string(self, path: str) -> None:
        n = self.u32()
        length = n if self.ros1 else n - 1  # CDR counts the terminating NUL
        if length < 0 or self.pos + n > len(self.buf):
            raise _NoPlan("string past the end")
        self.strings.append((path, self.pos, length))
        self.paths.append(path)
        self.pos += n

    def primitive(self, path: str, tname: str, count: int | None) -> None:
        if tname not in _PRIMITIVES:
            raise _NoPlan(f"unsupported type {tname}")
        code, size = _PRIMITIVES[tname]
        self.paths.append(path)
        if count == 0:
            self.numbers.append((path, self.pos, self.order + code, (0,)))
            return
        self.align(size)
        shape = () if count is None else (count,)
        self.numbers.append((path, self.pos, self.order + code, shape))
        self.pos += size * (count or 1)

    def message(self, msgtype: str, prefix: str) -> None:
        for name, (node, desc) in self.ts.fielddefs[msgtype][1]:
            self.field(prefix + name, node, desc)

    def field(self, path: str, node: int, desc) -> None:
        node = int(node)
        if node == BASE:
            tname = desc[0]
            if tname == "string":
                self.string(path)
            else:
                self.primitive(path, tname, None)
        elif node == NAME:
            self.message(desc, path + ".")
        elif node in (ARRAY, SEQUENCE):
            (sub_node, sub_desc), bound = desc
            count = bound if node == ARRAY else self.u32()
            sub_node = int(sub_node)
            if sub_node == BASE and sub_desc[0] != "string":
                self.primitive(path, sub_desc[0], count)
            else:
                for i in range(count):
                    self.field(f"{path}[{i}]", sub_node, sub_desc)
        else:
            raise _NoPlan(f"unsupported node {node}")

    def finish(self) -> Layout:
        slack = len(self.buf) - self.pos
        if slack < 0 or (self.ros1 and slack != 0) or (not self.ros1 and slack > 3):
            raise _NoPlan("walk does not match the message length")
        return Layout(len(self.buf), self.numbers, self.strings, self.prefixes, self.paths)


def plan_layout(decoder: Decoder, sample: bytes) -> Layout | None:
    walker = _Walker(decoder.typestore, sample, decoder.ros1)
    try:
        walker.message(decoder.msgtype, "")
        return walker.finish()
    except (_NoPlan, KeyError):
        return None


def _runs(numbers: list[tuple[str, int, str, tuple[int, ...]]]) -> list[tuple[int, str, list[tuple[str, int, int]]]]:
    """Adjacent fields of one dtype merged into runs: (offset, dtype, [(path, first element, count)]).

    One strided pass over the rows per run instead of one per field: Odometry's 85 float64 values
    after the frame ids are a single run.
    """
    runs: list[tuple[int, str, list[tuple[str, int, int]]]] = []
    end = -1
    for path, offset, code, shape in numbers:
        count = shape[0] if shape else 1
        size = np.dtype(code).itemsize
        if runs and runs[-1][1] == code and offset == end:
            start, _code, members = runs[-1]
            members.append((path if shape else path + "\0", (offset - start) // size, count))
        else:
            runs.append((offset, code, [(path if shape else path + "\0", 0, count)]))
        end = offset + size * count
    return runs


class _Block:
    """Messages of one length as a ``(k, size)`` uint8 array."""

    def __init__(self, block: np.ndarray) -> None:
        self.block = block

    def __len__(self) -> int:
        return self.block.shape[0]

    def row(self, i: int) -> bytes:
        return self.block[i].tobytes()

    def span(self, offset: int, width: int) -> np.ndarray:
        """Bytes ``offset`` to ``offset + width`` of every message, ``(k, width)``."""
        return self.block[:, offset : offset + width]

    def take(self, rows: np.ndarray) -> _Block:
        return _Block(self.block[rows])


class _Spans(_Block):
    """Messages of one length where a storage read them (``PackedData``): each span is gathered from
    the buffers, and no block of the whole messages is made."""

    def __init__(self, packed: PackedData, rows: np.ndarray) -> None:
        self.packed, self.rows = packed, rows

    def __len__(self) -> int:
        return self.rows.size

    def row(self, i: int) -> bytes:
        return self.packed[int(self.rows[i])]

    def span(self, offset: int, width: int) -> np.ndarray:
        return self.packed.gather(self.rows, offset, width)

    def take(self, rows: np.ndarray) -> _Spans:
        return _Spans(self.packed, self.rows[rows])


def _decode_block(block: _Block, layout: Layout) -> dict[str, np.ndarray]:
    """Columns of ``block`` (every message of the layout's shape)."""
    k = len(block)
    cols: dict[str, np.ndarray] = {}
    present = [entry for entry in layout.numbers if entry[3] != (0,)]
    for offset, code, members in _runs(present):
        dtype = np.dtype(code)
        width = sum(c for _p, _f, c in members)
        # The run's bytes in every message, copied out, then seen as numbers: as bytes, since the
        # numbers are rarely aligned in a message (CDR aligns from byte 4), and numpy copies unaligned
        # float64s one at a time, 5x slower.
        values = np.ascontiguousarray(block.span(offset, width * dtype.itemsize)).view(dtype)
        if not dtype.isnative:
            values = values.astype(dtype.newbyteorder("="))
        for path, first, count in members:
            if path.endswith("\0"):
                cols[path[:-1]] = values[:, first]
            else:
                cols[path] = values[:, first : first + count]
    for path, _o, code, shape in layout.numbers:
        if shape == (0,):
            cols[path] = np.zeros((k, 0), np.dtype(code).newbyteorder("="))
    for path, offset, length in layout.strings:
        text = block.span(offset, length)
        if k == 0 or length == 0 or bool(np.all(text == text[0])):
            value = text[0].tobytes().decode("utf-8", errors="replace") if k and length else ""
            column = np.empty(k, dtype=object)
            column.fill(value)
            cols[path] = column
        else:
            cols[path] = np.array([r.tobytes().decode("utf-8", errors="replace") for r in text], dtype=object)
    return {path: cols[path] for path in layout.paths}


def decode_bulk(decoder: Decoder, data: Sequence[bytes], *, max_layouts: int = 8) -> tuple[list[Group], np.ndarray]:
    """Groups decoded in bulk, and the positions left for one-by-one decoding."""
    n = len(data)
    groups: list[Group] = []
    leftover: list[np.ndarray] = []
    if n == 0:
        return groups, np.zeros(0, np.int64)
    packed = data if isinstance(data, PackedData) else None  # (then no bytes object per message)
    lengths = packed.lengths if packed is not None else np.fromiter(map(len, data), np.int64, n)
    for size in distinct(lengths):
        rows = np.flatnonzero(lengths == size)
        block: _Block
        if packed is not None:
            block = _Spans(packed, rows)
        else:
            buf = b"".join(data) if rows.size == n else b"".join([data[i] for i in rows.tolist()])
            block = _Block(np.frombuffer(buf, np.uint8).reshape(rows.size, int(size)))
        todo = np.arange(rows.size)
        for _ in range(max_layouts):
            if todo.size == 0:
                break
            sample = block.row(int(todo[0]))
            layout = plan_layout(decoder, sample)
            if layout is None:
                break
            whole = todo.size == rows.size  # the common case: no copy of the rows
            sub = block if whole else block.take(todo)
            ok = np.ones(todo.size, bool)
            ref = np.frombuffer(sample, np.uint8)
            for off in layout.prefixes:
                ok &= np.all(sub.span(off, 4) == ref[off : off + 4], axis=1)
            if ok.all():
                groups.append(Group(rows[todo], _decode_block(sub, layout)))
                todo = todo[:0]
                break
            groups.append(Group(rows[todo[ok]], _decode_block(sub.take(np.flatnonzero(ok)), layout)))
            todo = todo[~ok]
        if todo.size:
            leftover.append(rows[todo])
    rest = np.concatenate(leftover) if leftover else np.zeros(0, np.int64)
    return groups, np.sort(rest)


def flatten_message(msg: object, typestore, msgtype: str, prefix: str, out: dict[str, object]) -> None:
    """The same paths and values as the bulk decoder, from a deserialized message."""
    for name, (node, desc) in typestore.fielddefs[msgtype][1]:
        value = getattr(msg, name, None)
        if value is None:
            value = getattr(msg, f"{name}_", None)  # rosbags renames fields that are Python keywords
        path = prefix + name
        _flatten_value(value, int(node), desc, typestore, path, out)


def _flatten_value(value, node: int, desc, typestore, path: str, out: dict[str, object]) -> None:
    if node == BASE:
        out[path] = value
    elif node == NAME:
        flatten_message(value, typestore, desc, path + ".", out)
    else:
        (sub_node, sub_desc), _bound = desc
        sub_node = int(sub_node)
        if sub_node == BASE and sub_desc[0] != "string":
            code = _PRIMITIVES.get(sub_desc[0], ("f8", 8))[0]
            out[path] = np.asarray(value, dtype=code).reshape(-1)
        else:
            for i, item in enumerate(value):
                _flatten_value(item, sub_node, sub_desc, typestore, f"{path}[{i}]", out)


def decode_one_by_one(decoder: Decoder, data: Sequence[bytes], rows: np.ndarray) -> list[Group]:
    """Deserialize with rosbags and flatten; rows with the same paths and shapes form one group."""
    buckets: dict[tuple, list[tuple[int, dict[str, Any]]]] = {}
    for i in rows:
        flat: dict[str, Any] = {}  # arrays, strings and numbers (flatten_message)
        msg = decoder.deserialize(data[int(i)])
        flatten_message(msg, decoder.typestore, decoder.msgtype, "", flat)
        signature = tuple((k, np.shape(v)) for k, v in flat.items())
        buckets.setdefault(signature, []).append((int(i), flat))
    groups = []
    for signature, items in buckets.items():
        cols: dict[str, np.ndarray] = {}
        for key, _shape in signature:
            values = [flat[key] for _i, flat in items]
            first = values[0]
            if isinstance(first, str):
                cols[key] = np.array(values, dtype=object)
            else:
                cols[key] = np.asarray(values)
        groups.append(Group(np.array([i for i, _f in items], np.int64), cols))
    return groups


def decode_columns(decoder: Decoder, data: Sequence[bytes], *, bulk: bool = True) -> list[Group]:
    """All messages of ``data`` as column groups; ``bulk=False`` forces the rosbags path (for tests)."""
    if bulk:
        groups, rest = decode_bulk(decoder, data)
    else:
        groups, rest = [], np.arange(len(data), dtype=np.int64)
    if rest.size:
        groups.extend(decode_one_by_one(decoder, data, rest))
    return groups


def merge_groups(groups: list[Group], n: int, *, ragged: bool = False) -> dict[str, np.ndarray] | None:
    """One column set for all ``n`` rows, in input order.

    When the groups differ in paths or shapes (variable-length sequences: point clouds, joint
    states with changing joints) this gives None, or with ``ragged`` object columns holding each
    row's own value (None where a row lacks the path).
    """
    if not groups:
        return None
    keys = list(groups[0].columns)
    same_keys = all(list(g.columns) == keys for g in groups[1:])
    if same_keys and len(groups) == 1 and groups[0].rows.size == n and np.all(groups[0].rows == np.arange(n)):
        return groups[0].columns
    if not same_keys and not ragged:
        return None
    for g in groups[1:]:
        keys += [k for k in g.columns if k not in keys]
    rows = np.concatenate([g.rows for g in groups])
    order = np.argsort(rows, kind="stable")
    merged: dict[str, np.ndarray] = {}
    for key in keys:
        parts = [g.columns.get(key) for g in groups]
        present = [p for p in parts if p is not None]
        if len(present) == len(parts) and all(p.shape[1:] == present[0].shape[1:] for p in present):
            merged[key] = np.concatenate(present)[order]
            continue
        if not ragged:
            return None
        column = np.empty(rows.size, dtype=object)
        position = 0
        for g, part in zip(groups, parts, strict=True):
            for j in range(g.rows.size):
                column[position + j] = None if part is None else part[j]
            position += g.rows.size
        merged[key] = column[order]
    return merged
