"""``Log``: one recorded run, whatever its format, as topics you can inspect and read into records.

``open_log`` opens the files (``logs.opening``); a ``Log`` lists their topics (``logs.topics``),
decodes messages into columns (``logs.columns``) and builds typed records from them
(``logs.records_from_columns``), which it keeps: records are immutable, so a second read is free.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import LogDamagedError, TopicError, UsageError
from ddr_replay.logs import clock
from ddr_replay.logs.columns import decode_columns
from ddr_replay.logs.compression import DecompressionError, decompress_message
from ddr_replay.logs.extract import TF_TYPE
from ddr_replay.logs.opening import (
    SCENARIO_KEY,
    OpenedFiles,
    ReadOptions,
    close_files,
    open_files,
    read_scenario,
    salvage_storage,
)
from ddr_replay.logs.records_from_columns import concat_transforms, record_from_columns
from ddr_replay.logs.storage import ChannelStats, RawMessages, Storage
from ddr_replay.logs.storage.packed import concatenated
from ddr_replay.logs.topics import LogTopic, TopicInfo, group_topics
from ddr_replay.logs.typesys import Decoder, TypeResolver, check_distro, load_msg_paths
from ddr_replay.timebase import S

__all__ = ["SCENARIO_KEY", "TIME_SOURCES", "Log", "ReadOptions", "TopicInfo", "open_log"]

log = logging.getLogger("ddr_replay")

TIME_SOURCES = rec.TIME_SOURCES
_T = TypeVar("_T")


class Log:
    """An opened log. Use ``open_log``; close it (or use ``with``) to release files.

    What the files say is fixed at opening (``path``, ``format``, ``storage``, ``files``,
    ``custom_data``, ``scenario``); ``problems`` and ``skipped_messages`` grow as reading finds more.
    """

    def __init__(self, opened: OpenedFiles, options: ReadOptions) -> None:
        self.path = opened.path
        self.format = opened.format
        self.storage = opened.storage
        self.files = opened.files
        self.options = options
        self.custom_data = opened.custom_data
        self.ros_distro = opened.ros_distro
        self._problems = list(opened.problems)
        self.skipped_messages: dict[str, int] = {}  # topic -> undecodable messages (salvage)
        self.scenario, problem = read_scenario(opened.custom_data)  # info --json reports it
        if problem:
            self._note(problem)
        self._storages = list(opened.storages)  # a storage found damaged is replaced by its salvage
        self._folder = opened.folder
        self._tmp = opened.tmp
        self._compressed_messages = opened.compressed_messages
        self._topics = group_topics(self._storages)
        # caches, filled as topics are read
        self._resolver: TypeResolver | None = None
        self._decoders: dict[str, Decoder] = {}
        self._info: dict[str, TopicInfo] | None = None
        self._records: dict[tuple[str, str, bool], rec.TimeSeries] = {}
        self._raw: dict[str, list[RawMessages]] = {}  # prefetched, until read

    def __repr__(self) -> str:
        return f"Log(path={str(self.path)!r}, format={self.format!r}, storage={self.storage!r})"

    # -- lifecycle ----------------------------------------------------------------------------------
    def __enter__(self) -> Log:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        close_files(self._storages, self._tmp)
        self._storages = []
        self._records.clear()
        self._tmp = None

    @property
    def problems(self) -> tuple[str, ...]:
        """What the files, a rosbag2 folder's metadata and the reading so far found wrong."""
        return tuple(self._problems)

    # -- what is in it ------------------------------------------------------------------------------
    @property
    def topic_names(self) -> list[str]:
        return sorted(self._topics)

    def msgtype(self, topic: str) -> str:
        return self._require(topic).msgtype

    def topic_types(self) -> dict[str, str]:
        """name -> type of every topic that is not skipped, from the index alone (no pass over the
        messages; whether a topic decodes is known after ``topics()`` or when it is read)."""
        return {name: t.msgtype for name, t in sorted(self._topics.items()) if not t.skipped}

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics().values())

    def message_counts(self) -> dict[str, int | None]:
        """Messages per topic from the storages' indexes, without a pass (None where not indexed)."""
        out: dict[str, int | None] = {}
        for name, t in self._topics.items():
            counts = [c.count for _i, c in t.channels]
            known = [c for c in counts if c is not None]
            out[name] = sum(known) if len(known) == len(counts) else None
        return out

    @property
    def salvage_notes(self) -> list[str]:
        return [f"{s.path.name}: {s.salvage_note}" for s in self._storages if s.salvage_note] + [
            f"{topic}: {n} undecodable messages skipped" for topic, n in self.skipped_messages.items()
        ]

    def topics(self) -> dict[str, TopicInfo]:
        """Every topic with counts, log-time range and whether it decodes (one pass over the log)."""
        if self._info is None:
            stats: dict[tuple[int, int], ChannelStats] = {}
            for i in range(len(self._storages)):
                for key, st in self._call(i, lambda s: s.scan()).items():
                    stats[(i, key)] = st
            info = {}
            for name, topic in sorted(self._topics.items()):
                sts = [stats[(i, c.key)] for i, c in topic.channels if (i, c.key) in stats]
                count = sum(s.count for s in sts)
                firsts = [(s.first_ns, s.first_raw) for s in sts if s.first_ns is not None]
                first_ns, first_raw = min(firsts, key=lambda x: x[0]) if firsts else (None, None)
                lasts = [s.last_ns for s in sts if s.last_ns is not None]
                undone = None
                if first_raw is not None and self._compressed_messages:
                    try:
                        first_raw = decompress_message(first_raw)
                    except DecompressionError:  # damage: the read says so (or skips it with salvage)
                        first_raw = None
                        undone = "its first message does not decompress (metadata.yaml: zstd per message)"
                decodable, problem, source = self._check_decodable(topic, first_raw)
                if undone:  # no message was decoded: "decodes" would claim what nobody checked
                    decodable, problem = False, "; ".join(p for p in (problem, undone) if p)
                if decodable and first_raw is not None:
                    stamp_note = self._stamp_note(topic, first_raw, first_ns)
                    problem = "; ".join(p for p in (problem, stamp_note) if p) or None
                info[name] = TopicInfo(
                    name,
                    topic.msgtype,
                    count,
                    first_ns,
                    max(lasts) if lasts else None,
                    decodable,
                    problem,
                    source,
                )
            self._info = info
            self._check_counts(info)
        return self._info

    def quick_summary(self) -> tuple[int, int | None, int | None, float]:
        """(messages, first and last log time, duration s) from the storages' indexes and statistics:
        no pass over the messages (``topics()`` makes one, to check each topic decodes)."""
        if self._info is not None:
            return self.message_count, self.start_ns, self.end_ns, self.duration_s
        stats = [self._call(i, lambda s: s.quick_stats()) for i in range(len(self._storages))]
        firsts = [f for _n, f, _l in stats if f is not None]
        lasts = [last for _n, _f, last in stats if last is not None]
        n = sum(n for n, _f, _l in stats)
        if not firsts or not lasts:
            return n, None, None, 0.0
        start, end = min(firsts), max(lasts)
        return n, start, end, (end - start) / 1e9

    @property
    def start_ns(self) -> int | None:
        firsts = [t.first_ns for t in self.topics().values() if t.first_ns is not None]
        return min(firsts) if firsts else None

    @property
    def end_ns(self) -> int | None:
        lasts = [t.last_ns for t in self.topics().values() if t.last_ns is not None]
        return max(lasts) if lasts else None

    @property
    def duration_s(self) -> float:
        start, end = self.start_ns, self.end_ns
        return 0.0 if start is None or end is None else (end - start) / 1e9

    # -- reading ------------------------------------------------------------------------------------
    def decoder(self, topic: str) -> Decoder:
        """The decoder of ``topic``; a TopicError that names the type and how to supply it otherwise."""
        if topic in self._decoders:
            return self._decoders[topic]
        raw = self.read_raw(topic)
        return self._decoder_for(topic, raw.data[0] if raw.data else None)

    def _decoder_for(self, topic: str, sample: bytes | None) -> Decoder:
        t = self._require(topic)
        if topic in self._decoders:
            return self._decoders[topic]
        if t.skipped:
            raise TopicError(f"topic {topic} ({t.msgtype}) cannot be decoded: {t.problem}", path=self.path)
        decoder, note = self._resolver_for().resolve(t.msgtype, *t.definition(), sample)
        if decoder is None:
            raise TopicError(f"topic {topic} cannot be decoded: {note}", path=self.path)
        if note:
            log.info("%s: %s: %s", self.path, topic, note)
        self._decoders[topic] = decoder
        return decoder

    def prefetch(self, topics: Sequence[str]) -> None:
        """Read the serialized messages of ``topics`` in one pass over each storage (an MCAP chunk
        holds every topic: reading them one by one would decompress each chunk once per topic)."""
        wanted = [name for name in topics if name not in self._raw and not self._require(name).skipped]
        if len(wanted) < 2:
            return
        self._raw.update(self._read_topics(wanted, lambda s, keys: s.read(keys)))

    def _read_topics(
        self, names: Sequence[str], read: Callable[[Storage, list[int]], RawMessages]
    ) -> dict[str, list[RawMessages]]:
        """``read(storage, channel keys)`` once per storage for all of ``names``, split by topic (one
        part per storage that holds the topic)."""
        by_storage: dict[int, dict[int, str]] = {}
        for name in names:
            for i, c in self._topics[name].channels:
                by_storage.setdefault(i, {})[c.key] = name
        parts: dict[str, list[RawMessages]] = {name: [] for name in names}
        for i, key_topic in sorted(by_storage.items()):
            keys = list(key_topic)
            raw = self._call(i, lambda s: read(s, keys))  # noqa: B023 (called at once)
            if not raw.data:
                continue
            for name in dict.fromkeys(key_topic.values()):
                rows = np.flatnonzero(np.isin(raw.keys, [k for k, n in key_topic.items() if n == name]))
                if rows.size:
                    parts[name].append(raw.take(rows))
        return parts

    def read_raw(self, topic: str) -> RawMessages:
        """Serialized messages of ``topic`` in log-time order (across split files and channels)."""
        t = self._require(topic)
        if topic in self._raw:
            return self._merge_parts(self._raw.pop(topic), topic)
        parts = []
        for i in sorted({i for i, _c in t.channels}):
            keys = [c.key for j, c in t.channels if j == i]
            parts.append(self._call(i, lambda s: s.read(keys)))  # noqa: B023 (called at once)
        return self._merge_parts([p for p in parts if p.data], topic)

    def _merge_parts(self, parts: list[RawMessages], topic: str) -> RawMessages:
        if not parts:
            return RawMessages.empty()
        if len(parts) == 1:
            raw = parts[0]
        else:
            t_all = np.concatenate([p.log_ns for p in parts])
            order = np.argsort(t_all, kind="stable")
            keys = np.concatenate([p.keys for p in parts])
            raw = RawMessages(keys, t_all, concatenated([p.data for p in parts])).take(order)
        if self._compressed_messages:
            raw = self._decompressed(raw, topic)
        return raw

    def _decompressed(self, raw: RawMessages, topic: str) -> RawMessages:
        """Per-message compression undone; a message that does not decompress is damage: an error
        naming the topic, or with salvage left out and counted as an undecodable message."""
        data, ok = [], []
        for j, d in enumerate(raw.data):
            try:
                data.append(decompress_message(d))
                ok.append(j)
            except DecompressionError as err:
                if not self.options.salvage:
                    raise LogDamagedError(
                        f"topic {topic}: the message logged at {int(raw.log_ns[j])} ns does not decompress "
                        f"({err}); `salvage` skips such messages one by one",
                        path=self.path,
                    ) from None
        if len(ok) == len(raw.data):
            return RawMessages(raw.keys, raw.log_ns, data)
        return self._skipped(topic, raw, ok, data, "do not decompress")

    def messages(self, topic: str) -> Iterator[tuple[int, object]]:
        """(log time, rosbags message object) of every message of ``topic``: for types without records."""
        raw = self.read_raw(topic)
        decoder = self._decoder_for(topic, raw.data[0] if raw.data else None)
        for t, data in zip(raw.log_ns.tolist(), raw.data, strict=True):
            yield t, decoder.deserialize(data)

    def read(self, topic: str, *, time: str = "header", bulk: bool = True) -> rec.TimeSeries:
        """All messages of ``topic`` as a typed record ordered by ``time`` ("header" or "log").

        ``header`` falls back to log time, with a warning, for types without a header and for topics
        whose stamps are zero. ``bulk=False`` decodes every message with rosbags (the reference path).
        Records are immutable, so a second read of the same topic returns the first one's record.
        """
        if time not in TIME_SOURCES:
            raise UsageError(f"`time` {time!r}: choose header or log")
        key = (topic, time, bulk)
        if key not in self._records:
            series = self._read(topic, time=time, bulk=bulk)
            for value in vars(series).values():
                if isinstance(value, np.ndarray):
                    value.flags.writeable = False  # shared between readers: nobody may change it
            self._records[key] = series
        return self._records[key]

    def _read(self, topic: str, *, time: str, bulk: bool) -> rec.TimeSeries:
        return self._decode(topic, self.read_raw(topic), time=time, bulk=bulk)

    def _decode(self, topic: str, raw: RawMessages, *, time: str, bulk: bool) -> rec.TimeSeries:
        t = self._require(topic)
        decoder = self._decoder_for(topic, raw.data[0] if raw.data else None)
        n = len(raw.data)
        try:
            groups = decode_columns(decoder, raw.data, bulk=bulk)
        except Exception as err:  # a message that does not decode names the topic
            if not self.options.salvage:
                raise TopicError(
                    f"topic {topic}: a message does not decode as {t.msgtype} ({err}); `salvage` "
                    "skips such messages one by one",
                    path=self.path,
                ) from None
            raw = self._decodable_only(topic, decoder, raw, err)
            n = len(raw.data)
            groups = decode_columns(decoder, raw.data, bulk=bulk)
        series, has_header = record_from_columns(topic, t.msgtype, raw.log_ns, groups, n)
        return clock.order_by(self._offset(series), time, has_header=has_header, where=self.path)

    @property
    def can_read_windows(self) -> bool:
        """Whether ``windows`` reads only each window's messages (MCAP chunks, an indexed sqlite3
        table); a ROS 1 bag or a salvaged log would be read whole for every window."""
        return bool(self._storages) and all(s.can_read_ranges for s in self._storages)

    def windows(
        self, topics: Sequence[str], *, seconds: float = 30.0, time: str = "header"
    ) -> Iterator[dict[str, rec.TimeSeries]]:
        """The messages of ``topics`` window by window of log time (``seconds`` each, from the first
        message), decoded as ``read`` decodes them but not kept: one pass over a long log in bounded
        memory. Each window's series is ordered by ``time`` within the window."""
        if time not in TIME_SOURCES:
            raise UsageError(f"`time` {time!r}: choose header or log")
        _n, first, last, _d = self.quick_summary()
        names = [name for name in dict.fromkeys(topics) if not self._require(name).skipped]
        if first is None or last is None or not names:
            return
        step = max(1, int(seconds * 1e9))
        for start in range(first, last + 1, step):

            def read(s: Storage, keys: list[int], a: int = start) -> RawMessages:
                return s.read_range(keys, a, a + step)

            parts = self._read_topics(names, read)
            yield {
                name: self._decode(name, self._merge_parts(p, name), time=time, bulk=True) for name, p in parts.items()
            }

    def read_many(self, topics: Sequence[str], *, time: str = "header") -> dict[str, rec.TimeSeries]:
        """Several topics on one clock: topics stamped in another clock domain than the majority (or not
        stamped at all) are moved onto it through their log times, so that they can be fused."""
        self.prefetch([n for n in topics if (n, time, True) not in self._records])
        series = {name: self.read(name, time=time) for name in topics}
        return clock.to_common_clock(series, where=self.path) if time == "header" else series

    def transforms(self, *, time: str = "header", static_only: bool = False) -> rec.TransformSamples | None:
        """/tf and /tf_static (any namespace) as one record, or None when the log has neither;
        ``static_only``: the /tf_static topics alone."""
        names = [
            n
            for n, t in self._topics.items()
            if t.msgtype == TF_TYPE and not t.skipped and (not static_only or n.rstrip("/").endswith("tf_static"))
        ]
        if not names:
            return None
        parts = [self.read(n, time=time) for n in names]
        return concat_transforms(parts)  # type: ignore[arg-type]

    # -- internals ----------------------------------------------------------------------------------
    def _offset(self, series: S) -> S:
        """--time-offset: the topic's times moved by -SECONDS (ddr_replay.logs.offsets)."""
        from ddr_replay.logs.offsets import shifted, topic_of

        for spec, seconds in self.options.time_offsets:
            if topic_of(spec) == series.topic:
                series = shifted(series, seconds)
        return series

    def _require(self, topic: str) -> LogTopic:
        if topic not in self._topics:
            names = ", ".join(sorted(self._topics)) or "none"
            raise TopicError(f"no topic {topic} in this log (topics: {names})", path=self.path)
        return self._topics[topic]

    def _resolver_for(self) -> TypeResolver:
        if self._resolver is None:
            distro = check_distro(self.options.distro)
            if distro is None and self.ros_distro:
                try:
                    distro = check_distro(self.ros_distro)
                except UsageError:
                    distro = None
            self._resolver = TypeResolver(
                ros1=self.format == "rosbag1", distro=distro, msg_types=load_msg_paths(self.options.msg_paths)
            )
        return self._resolver

    def _decodable_only(self, topic: str, decoder: Decoder, raw: RawMessages, err: Exception) -> RawMessages:
        """--salvage: the messages of ``raw`` that decode, one by one; those that do not are counted."""
        ok = []
        for j, data in enumerate(raw.data):
            try:
                decode_columns(decoder, [data], bulk=False)
                ok.append(j)
            except Exception:  # damaged bytes fail in any way
                continue
        what = f"do not decode as {self._require(topic).msgtype} ({type(err).__name__})"
        return self._skipped(topic, raw, ok, [raw.data[j] for j in ok], what)

    def _skipped(self, topic: str, raw: RawMessages, ok: list[int], data: list[bytes], what: str) -> RawMessages:
        """--salvage: ``raw`` kept at rows ``ok`` (their bytes ``data``); the others counted and noted."""
        bad = len(raw.data) - len(ok)
        note = f"topic {topic}: {bad} of {len(raw.data)} messages {what}; skipped (--salvage)"
        self._note(note)
        self.skipped_messages[topic] = self.skipped_messages.get(topic, 0) + bad
        log.warning("%s: %s", self.path, note)
        keep = np.asarray(ok, np.int64)
        return RawMessages(raw.keys[keep], raw.log_ns[keep], data)

    def _check_decodable(self, topic: LogTopic, sample: bytes | None) -> tuple[bool, str | None, str | None]:
        if topic.skipped:
            return False, topic.problem, None
        decoder, note = self._resolver_for().resolve(topic.msgtype, *topic.definition(), sample)
        problem = "; ".join(p for p in (topic.problem, note) if p) or None
        if decoder is not None:
            self._decoders.setdefault(topic.name, decoder)
            return True, problem, decoder.source
        return False, problem, None

    def _stamp_note(self, topic: LogTopic, sample: bytes, first_log_ns: int | None) -> str | None:
        """Say when header stamps are zero or in another clock than the recorder's."""
        try:
            msg = self._decoders[topic.name].deserialize(sample)
        except Exception:
            return None
        header = getattr(msg, "header", None)
        transforms = getattr(msg, "transforms", None) if topic.msgtype == TF_TYPE else None
        if header is None and transforms:
            header = transforms[0].header
        stamp = getattr(header, "stamp", None)
        if stamp is None or first_log_ns is None or topic.name.rstrip("/").endswith("tf_static"):
            # static transforms are latched: their stamp is when they were set, not when recorded
            return None
        stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        if stamp_ns == 0:
            return "header stamps are zero; ordered by log time"
        return clock.domain_note(stamp_ns - first_log_ns)

    def _check_counts(self, info: dict[str, TopicInfo]) -> None:
        if self._folder is None:
            return
        for name, claimed in self._folder.topic_counts.items():
            held = info[name].count if name in info else 0
            if name not in info:
                self._note(f"metadata.yaml lists topic {name}, which the storage does not hold")
            elif claimed != held:
                self._note(f"metadata.yaml counts {claimed} messages on {name}; the storage holds {held}")

    def _note(self, problem: str) -> None:
        if problem not in self._problems:
            self._problems.append(problem)

    def _call(self, i: int, fn: Callable[[Storage], _T]) -> _T:
        """Run ``fn(storage)``; with --salvage, a storage found damaged mid-read is salvaged and retried."""
        try:
            return fn(self._storages[i])
        except LogDamagedError as err:
            if not self.options.salvage or self._storages[i].salvage_note:
                raise
            damaged = self._storages[i]
            salvaged = salvage_storage(damaged.path)
            damaged.close()
            self._storages[i] = salvaged
            self._info = None
            if sum(s.quick_stats()[0] for s in self._storages) == 0:
                raise LogDamagedError(
                    f"`salvage` recovered no message: {salvaged.path.name}: {salvaged.salvage_note}", path=self.path
                ) from err
            log.warning("%s: --salvage %s: %s", self.path, salvaged.path.name, salvaged.salvage_note)
            return fn(salvaged)


def open_log(path: str | Path, options: ReadOptions | None = None) -> Log:
    """Open a log by path: a rosbag2 folder (or its metadata.yaml), a bare ``.db3`` / ``.mcap`` storage
    file, a plain MCAP file or a ROS 1 ``.bag``. Nothing is ever written into or beside the input."""
    from ddr_replay.logs.offsets import topic_of

    options = options or ReadOptions()
    result = Log(open_files(Path(path), options.salvage), options)
    missing = [spec for spec, _s in options.time_offsets if topic_of(spec) not in result.topic_names]
    if missing:
        result.close()
        raise TopicError(
            f"`time_offsets` {missing[0]}: no topic {topic_of(missing[0])} in this log (topics: "
            f"{', '.join(result.topic_names) or 'none'})",
            path=result.path,
        )
    notes = result.salvage_notes
    if notes and result.quick_summary()[0] == 0:
        result.close()
        raise LogDamagedError(f"`salvage` recovered no message: {'; '.join(notes)}", path=result.path)
    for note in notes:
        log.warning("%s: --salvage %s", result.path, note)
    return result
