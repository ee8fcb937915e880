"""``Log``: one recorded run, whatever its format, as topics you can inspect and read into records."""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import LogDamagedError, LogError, TopicError, UsageError
from ddr_replay.logs import clock
from ddr_replay.logs.columns import decode_columns, merge_groups
from ddr_replay.logs.detect import classify, sniff
from ddr_replay.logs.extract import EXTRACTORS, TF_TYPE, header_fields, transform_rows
from ddr_replay.logs.rosbag2 import FolderInfo, decompress_files, make_tmpdir, read_folder
from ddr_replay.logs.storage import Channel, ChannelStats, RawMessages, Storage
from ddr_replay.logs.typesys import Decoder, TypeResolver, check_distro, is_service_event, load_msg_paths
from ddr_replay.timebase import S

log = logging.getLogger("ddr_replay")

SCENARIO_KEY = "ddr_replay.scenario"  # custom_data key (rosbag2) / metadata record (MCAP) of a scenario
TIME_SOURCES = rec.TIME_SOURCES


@dataclass(frozen=True)
class ReadOptions:
    """How to open a log: type sources and damage handling."""

    distro: str | None = None  # ROS distribution typestore; None: the log's own, else humble / noetic
    msg_paths: tuple[Path, ...] = ()  # folders with <package>/msg/<Type>.msg
    salvage: bool = False  # read what precedes damage instead of failing
    time_offsets: tuple[tuple[str, float], ...] = ()  # (topic, s): its stamps are s late; moved by -s on reading


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int  # messages stored
    first_ns: int | None  # log time of the first and last message
    last_ns: int | None
    decodable: bool
    problem: str | None
    definition_source: str | None  # "log", "humble typestore", "irobot_create_msgs (bundled)", ...

    @property
    def rate_hz(self) -> float | None:
        if self.count < 2 or self.first_ns is None or self.last_ns is None or self.last_ns <= self.first_ns:
            return None
        return (self.count - 1) / ((self.last_ns - self.first_ns) / 1e9)


@dataclass
class _Topic:
    name: str
    msgtype: str
    channels: list[tuple[int, Channel]]  # (storage index, channel) of the chosen type
    problem: str | None = None
    skipped: bool = False  # never decoded (service events, non-CDR encodings)


@dataclass
class Log:
    """An opened log. Use ``open_log``; close it (or use ``with``) to release files."""

    path: Path
    format: str  # "rosbag2", "rosbag1" or "mcap"
    storage: str  # "sqlite3", "mcap" or "rosbag1"
    files: list[Path]
    options: ReadOptions
    problems: list[str] = field(default_factory=list)
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str | None = None
    _storages: list[Storage] = field(default_factory=list, repr=False)
    _topics: dict[str, _Topic] = field(default_factory=dict, repr=False)
    _resolver: TypeResolver | None = field(default=None, repr=False)
    _decoders: dict[str, Decoder] = field(default_factory=dict, repr=False)
    _info: dict[str, TopicInfo] | None = field(default=None, repr=False)
    _folder: FolderInfo | None = field(default=None, repr=False)
    _tmp: object = field(default=None, repr=False)
    _compressed_messages: bool = False
    _records: dict = field(default_factory=dict, repr=False)
    _raw: dict = field(default_factory=dict, repr=False)  # prefetched, until read
    skipped_messages: dict[str, int] = field(default_factory=dict)  # topic -> undecodable messages (--salvage)

    # -- lifecycle ----------------------------------------------------------------------------------
    def __enter__(self) -> Log:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for s in self._storages:
            with contextlib.suppress(Exception):  # closing must not hide the real error
                s.close()
        self._storages = []
        self._records.clear()
        if self._tmp is not None:
            self._tmp.cleanup()  # type: ignore[attr-defined]
            self._tmp = None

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

    @property
    def scenario(self) -> dict | None:
        """The scenario a generated log carries (``info --json`` reports it), or None."""
        text = self.custom_data.get(SCENARIO_KEY)
        if not text:
            return None
        from ddr_replay.errors import ConfigError
        from ddr_replay.jsonio import loads

        try:
            value = loads(text, "scenario in the log")
        except ConfigError as err:
            self._note(f"{err.message}; ignored")
            return None
        return value if isinstance(value, dict) else None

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
                first_raw = self._maybe_decompress(first_raw) if first_raw is not None else None
                decodable, problem, source = self._check_decodable(topic, first_raw)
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
        start, end = (min(firsts), max(lasts)) if firsts else (None, None)
        return sum(n for n, _f, _l in stats), start, end, 0.0 if start is None else (end - start) / 1e9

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
        decoder, note = self._resolver_for().resolve(t.msgtype, *self._definition(t), sample)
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
            raw = self._call(i, lambda s, keys=list(key_topic): read(s, keys))
            if not raw.data:
                continue
            topic_of = np.array([key_topic[int(k)] for k in raw.keys], dtype=object)
            for name in set(key_topic.values()):
                rows = np.flatnonzero(topic_of == name)
                if rows.size:
                    parts[name].append(raw.take(rows))
        return parts

    def read_raw(self, topic: str) -> RawMessages:
        """Serialized messages of ``topic`` in log-time order (across split files and channels)."""
        t = self._require(topic)
        if topic in self._raw:
            return self._merge_parts(self._raw.pop(topic))
        parts = []
        for i in sorted({i for i, _c in t.channels}):
            keys = [c.key for j, c in t.channels if j == i]
            parts.append(self._call(i, lambda s, keys=keys: s.read(keys)))
        return self._merge_parts([p for p in parts if p.data])

    def _merge_parts(self, parts: list[RawMessages]) -> RawMessages:
        if not parts:
            return RawMessages.empty()
        if len(parts) == 1:
            raw = parts[0]
        else:
            t_all = np.concatenate([p.log_ns for p in parts])
            order = np.argsort(t_all, kind="stable")
            data = [d for p in parts for d in p.data]
            raw = RawMessages(np.concatenate([p.keys for p in parts])[order], t_all[order], [data[j] for j in order])
        if self._compressed_messages:
            raw = RawMessages(raw.keys, raw.log_ns, [self._maybe_decompress(d) for d in raw.data])
        return raw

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
            raise UsageError(f"--time {time!r}: choose header or log")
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
                    f"topic {topic}: a message does not decode as {t.msgtype} ({err}); --salvage "
                    "skips such messages one by one",
                    path=self.path,
                ) from None
            raw = self._decodable_only(topic, decoder, raw, err)
            n = len(raw.data)
            groups = decode_columns(decoder, raw.data, bulk=bulk)
        if t.msgtype == TF_TYPE:
            return self._transforms(topic, raw, groups, time)
        entry = EXTRACTORS.get(t.msgtype)
        # Types without a record may change shape from message to message (point clouds): ragged columns.
        cols = (merge_groups(groups, n, ragged=entry is None) if n else None) or {}
        if entry is None:
            header_ns, frame_id = header_fields(cols, n, "header.stamp.sec" in cols)
            fields = (
                {k: v for k, v in cols.items() if not k.startswith("header.")} if "header.stamp.sec" in cols else cols
            )
            series: rec.TimeSeries = rec.GenericSamples(
                topic=topic,
                msgtype=t.msgtype,
                time_source="log",
                t_ns=raw.log_ns,
                header_ns=header_ns,
                log_ns=raw.log_ns,
                frame_id=frame_id,
                fields=fields,
            )
        else:
            cls, has_header, extract = entry
            header_ns, frame_id = header_fields(cols, n, has_header)
            fields = extract(cols, n) if n else _empty_fields(cls)
            series = cls(
                topic=topic,
                msgtype=t.msgtype,
                time_source="log",
                t_ns=raw.log_ns,
                header_ns=header_ns,
                log_ns=raw.log_ns,
                frame_id=frame_id,
                **fields,
            )
        series = self._offset(series)
        return clock.order_by(
            series, time, has_header=entry[1] if entry else "header.stamp.sec" in cols, where=self.path
        )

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
            raise UsageError(f"--time {time!r}: choose header or log")
        _n, first, last, _d = self.quick_summary()
        names = [name for name in dict.fromkeys(topics) if not self._require(name).skipped]
        if first is None or last is None or not names:
            return
        step = max(1, int(seconds * 1e9))
        for start in range(first, last + 1, step):

            def read(s: Storage, keys: list[int], a: int = start) -> RawMessages:
                return s.read_range(keys, a, a + step)

            parts = self._read_topics(names, read)
            yield {name: self._decode(name, self._merge_parts(p), time=time, bulk=True) for name, p in parts.items()}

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
        return _concat_transforms(parts)  # type: ignore[arg-type]

    # -- internals ----------------------------------------------------------------------------------
    def _transforms(self, topic: str, raw: RawMessages, groups, time: str) -> rec.TransformSamples:
        position, c = transform_rows(groups)
        log_ns = raw.log_ns[position] if position.size else np.zeros(0, np.int64)
        is_static = topic.rstrip("/").endswith("tf_static")
        series = rec.TransformSamples(
            topic=topic,
            msgtype=TF_TYPE,
            time_source="log",
            t_ns=log_ns,
            header_ns=c["stamp"],
            log_ns=log_ns,
            frame_id=c["parent"],
            child_frame_id=c["child"],
            translation=c["t"],
            rotation=c["q"],
            is_static=np.full(position.size, is_static),
        )
        return clock.order_by(self._offset(series), time, has_header=True, where=self.path)

    def _offset(self, series: S) -> S:
        """--time-offset: the topic's times moved by -SECONDS (ddr_replay.logs.offsets)."""
        from ddr_replay.logs.offsets import shifted, topic_of

        for spec, seconds in self.options.time_offsets:
            if topic_of(spec) == series.topic:
                series = shifted(series, seconds)
        return series

    def _require(self, topic: str) -> _Topic:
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

    def _decodable_only(self, topic: str, decoder, raw: RawMessages, err: Exception) -> RawMessages:
        """--salvage: the messages of ``raw`` that decode, one by one; those that do not are counted."""
        ok = []
        for j, data in enumerate(raw.data):
            try:
                decode_columns(decoder, [data], bulk=False)
                ok.append(j)
            except Exception:  # damaged bytes fail in any way
                continue
        bad = len(raw.data) - len(ok)
        note = (
            f"topic {topic}: {bad} of {len(raw.data)} messages do not decode as {self._require(topic).msgtype} "
            f"({type(err).__name__}); skipped (--salvage)"
        )
        self._note(note)
        self.skipped_messages[topic] = bad
        log.warning("%s: %s", self.path, note)
        keep = np.asarray(ok, np.int64)
        return RawMessages(raw.keys[keep], raw.log_ns[keep], [raw.data[j] for j in ok])

    @staticmethod
    def _definition(topic: _Topic) -> tuple[str, str]:
        for _i, c in topic.channels:
            if c.definition:
                return c.definition, c.definition_format
        for _i, c in topic.channels:  # a stored schema that is empty: a type without fields
            if c.definition_format:
                return "", c.definition_format
        return "", ""

    def _check_decodable(self, topic: _Topic, sample: bytes | None) -> tuple[bool, str | None, str | None]:
        if topic.skipped:
            return False, topic.problem, None
        decoder, note = self._resolver_for().resolve(topic.msgtype, *self._definition(topic), sample)
        problem = "; ".join(p for p in (topic.problem, note) if p) or None
        if decoder is not None:
            self._decoders.setdefault(topic.name, decoder)
            return True, problem, decoder.source
        return False, problem, None

    def _stamp_note(self, topic: _Topic, sample: bytes, first_log_ns: int | None) -> str | None:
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
        if problem not in self.problems:
            self.problems.append(problem)

    def _call(self, i: int, fn):
        """Run ``fn(storage)``; with --salvage, a storage found damaged mid-read is salvaged and retried."""
        try:
            return fn(self._storages[i])
        except LogDamagedError as err:
            if not self.options.salvage or self._storages[i].salvage_note:
                raise
            damaged = self._storages[i]
            salvaged = _salvage(damaged.path)
            damaged.close()
            self._storages[i] = salvaged
            self._info = None
            if sum(s.quick_stats()[0] for s in self._storages) == 0:
                raise LogDamagedError(
                    f"--salvage recovered no message: {salvaged.path.name}: {salvaged.salvage_note}", path=self.path
                ) from err
            log.warning("%s: --salvage %s: %s", self.path, salvaged.path.name, salvaged.salvage_note)
            return fn(salvaged)

    def _maybe_decompress(self, data: bytes) -> bytes:
        if not self._compressed_messages:
            return data
        return _decompress_message(data)


def _empty_fields(cls: type[rec.TimeSeries]) -> dict:
    import dataclasses

    shapes = {
        "position": (0, 3),
        "orientation": (0, 4),
        "linear_velocity": (0, 3),
        "angular_velocity": (0, 3),
        "linear": (0, 3),
        "angular": (0, 3),
        "linear_acceleration": (0, 3),
        "pose_covariance": (0, 6, 6),
        "twist_covariance": (0, 6, 6),
        "covariance": (0, 6, 6),
        "orientation_covariance": (0, 3, 3),
        "angular_velocity_covariance": (0, 3, 3),
        "linear_acceleration_covariance": (0, 3, 3),
    }
    base = {f.name for f in dataclasses.fields(rec.TimeSeries)}
    out = {}
    for f in dataclasses.fields(cls):
        if f.name in base:
            continue
        out[f.name] = np.zeros(shapes.get(f.name, (0,)), dtype=object if f.name.endswith("frame_id") else float)
    return out


def _concat_transforms(parts: list[rec.TransformSamples]) -> rec.TransformSamples:
    if len(parts) == 1:
        return parts[0]
    cat = {
        k: np.concatenate([getattr(p, k) for p in parts])
        for k in ("t_ns", "header_ns", "log_ns", "frame_id", "child_frame_id", "translation", "rotation", "is_static")
    }
    order = np.argsort(cat["t_ns"], kind="stable")
    sources = {p.time_source for p in parts}
    return rec.TransformSamples(
        topic=",".join(p.topic for p in parts),
        msgtype=TF_TYPE,
        time_source=sources.pop() if len(sources) == 1 else "mixed",
        **{k: v[order] for k, v in cat.items()},
    )


@functools.cache
def _zstd():
    try:
        from compression import zstd  # Python 3.14+
    except ImportError:
        from backports import zstd  # rosbags' own dependency before 3.14
    return zstd


@functools.cache
def _message_decompressor():
    import zstandard  # mcap's dependency: one reusable context, 40x faster per message than a new one

    return zstandard.ZstdDecompressor()


def _decompress_message(data: bytes) -> bytes:
    """One zstd frame of a per-message compressed bag."""
    import zstandard

    try:
        return _message_decompressor().decompress(data)
    except zstandard.ZstdError:  # a frame without its content size (streamed): the general reader
        return _zstd().decompress(data)


# -- opening -----------------------------------------------------------------------------------------
def _open_storage(path: Path, salvage: bool) -> Storage:
    from ddr_replay.logs.storage.mcap_storage import McapStorage, is_ros2_profile, load_mcap_generic
    from ddr_replay.logs.storage.rosbag1_storage import Rosbag1Storage
    from ddr_replay.logs.storage.sqlite_storage import Sqlite3Storage

    kind = sniff(path)
    try:
        if kind == "sqlite3":
            return Sqlite3Storage(path)
        if kind == "mcap":
            if not is_ros2_profile(path):
                return load_mcap_generic(path, salvage=salvage)
            try:
                return McapStorage(path)
            except LogDamagedError:
                # rosbags refuses files with schemas it does not know (protobuf, jsonschema): the record
                # reader says whether the file is really damaged; if not, those topics are reported
                return load_mcap_generic(path, salvage=False)
        if kind == "rosbag1":
            return Rosbag1Storage(path)
    except LogDamagedError:
        if not salvage:
            raise
        return _salvage(path)
    if kind == "empty":
        raise LogDamagedError("storage file is empty (0 bytes)", path=path)
    raise LogError(f"not a storage file this reader knows (signature: {kind})", path=path)


def _salvage(path: Path) -> Storage:
    from ddr_replay.logs.storage.mcap_storage import load_mcap_generic
    from ddr_replay.logs.storage.rosbag1_storage import salvage_rosbag1
    from ddr_replay.logs.storage.sqlite_storage import salvage_sqlite3

    kind = sniff(path)
    if kind == "sqlite3":
        return salvage_sqlite3(path)
    if kind == "mcap":
        return load_mcap_generic(path, salvage=True)
    if kind == "rosbag1":
        return salvage_rosbag1(path)
    raise LogDamagedError(f"nothing to salvage: not a known storage (signature: {kind})", path=path)


def open_log(path: str | Path, options: ReadOptions | None = None) -> Log:
    """Open a log by path: a rosbag2 folder (or its metadata.yaml), a bare ``.db3`` / ``.mcap`` storage
    file, a plain MCAP file or a ROS 1 ``.bag``. Nothing is ever written into or beside the input."""
    options = options or ReadOptions()
    path = Path(path)
    kind = classify(path)
    problems: list[str] = []
    folder_info = None
    tmp = None
    if kind == "rosbag2-folder":
        folder = path if path.is_dir() else path.parent
        folder_info = read_folder(folder)
        problems += folder_info.problems
        files = folder_info.files
        if not files:
            why = [p for p in folder_info.problems if p.startswith("metadata.yaml names storage file")]
            raise LogError(
                "rosbag2 folder holds no storage file (.db3 or .mcap)" + "".join(f"; {w}" for w in why), path=folder
            )
        if folder_info.compression_mode == "file":
            tmp = make_tmpdir()
            files = decompress_files(files, Path(tmp.name))
        path = folder
    else:
        files = [path]

    storages: list[Storage] = []
    try:
        for f in files:
            storages.append(_open_storage(f, options.salvage))
    except BaseException:
        for s in storages:
            s.close()
        if tmp is not None:
            tmp.cleanup()
        raise

    kinds = sorted({s.kind for s in storages})
    storage_kind = kinds[0] if len(kinds) == 1 else "+".join(kinds)
    if kind == "rosbag1":
        fmt = "rosbag1"
    elif kind == "mcap":
        fmt = "rosbag2" if "rosbag2" in _metadata_names(storages[0]) else "mcap"
    else:
        fmt = "rosbag2"
    custom: dict[str, str] = {}
    for s in storages:
        custom.update(s.custom_data)
    if folder_info is not None:
        custom.update(folder_info.custom_data)
        if folder_info.storage_identifier and folder_info.storage_identifier != storage_kind:
            problems.append(
                f"metadata.yaml says storage {folder_info.storage_identifier}; the files are {storage_kind}"
            )

    result = Log(
        path=path,
        format=fmt,
        storage=storage_kind,
        files=list(files),
        options=options,
        problems=problems,
        custom_data=custom,
        ros_distro=folder_info.ros_distro if folder_info else None,
        _storages=storages,
        _folder=folder_info,
        _tmp=tmp,
        _compressed_messages=bool(folder_info and folder_info.compression_mode == "message"),
    )
    result._topics = _group_topics(storages)
    from ddr_replay.logs.offsets import topic_of

    missing = [spec for spec, _s in options.time_offsets if topic_of(spec) not in result._topics]
    if missing:
        result.close()
        raise TopicError(
            f"--time-offset {missing[0]}: no topic {topic_of(missing[0])} in this log (topics: "
            f"{', '.join(sorted(result._topics)) or 'none'})",
            path=path,
        )
    notes = result.salvage_notes
    if notes and result.quick_summary()[0] == 0:
        result.close()
        raise LogDamagedError(f"--salvage recovered no message: {'; '.join(notes)}", path=path)
    for note in notes:
        log.warning("%s: --salvage %s", path, note)
    return result


def _metadata_names(storage: Storage) -> set[str]:
    return set(getattr(storage, "metadata_records", ()) or ())


def _group_topics(storages: list[Storage]) -> dict[str, _Topic]:
    by_topic: dict[str, list[tuple[int, Channel]]] = {}
    for i, s in enumerate(storages):
        for c in s.channels:
            by_topic.setdefault(c.topic, []).append((i, c))
    topics = {}
    for name, chans in by_topic.items():
        counts: dict[str, int] = {}
        for _i, c in chans:
            counts[c.msgtype] = counts.get(c.msgtype, 0) + (c.count or 0)
        msgtype = max(counts, key=lambda k: (counts[k], k))
        chosen = [(i, c) for i, c in chans if c.msgtype == msgtype]
        topic = _Topic(name, msgtype, chosen)
        others = sorted(set(counts) - {msgtype})
        if others:
            topic.problem = f"also recorded as {', '.join(others)}; those messages are skipped"
        serializations = {c.serialization for _i, c in chosen}
        if is_service_event(msgtype):
            topic.problem, topic.skipped = f"service event topic ({msgtype}); skipped", True
        elif not msgtype:
            topic.problem, topic.skipped = "no schema (schemaless channel); skipped", True
        elif serializations - {"cdr", "ros1"}:
            enc = ", ".join(sorted(serializations - {"cdr", "ros1"}))
            topic.problem, topic.skipped = f"message encoding {enc} is not ROS CDR; skipped", True
        topics[name] = topic
    return topics
