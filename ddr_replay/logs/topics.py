"""A log's topics from its storages' channels: one message type per topic, and what is never decoded."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ddr_replay.logs.storage import Channel, Storage
from ddr_replay.logs.typesys import is_service_event

MIN_RATE_COUNT = 3
MIN_RATE_SPAN_S = 1.0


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
        """Messages per second over the topic's span; None for fewer than 3 messages or a span under
        1 s: a burst (two latched /tf_static messages 0.1 ms apart read "9958.57 Hz"), not a rate."""
        if self.count < MIN_RATE_COUNT or self.first_ns is None or self.last_ns is None:
            return None
        span_s = (self.last_ns - self.first_ns) / 1e9
        return None if span_s < MIN_RATE_SPAN_S else (self.count - 1) / span_s


@dataclass(frozen=True)
class LogTopic:
    """A topic as the storages hold it, before any message is read."""

    name: str
    msgtype: str
    channels: tuple[tuple[int, Channel], ...]  # (storage index, channel) of the chosen type
    problem: str | None = None
    skipped: bool = False  # never decoded (service events, non-CDR encodings)

    def definition(self) -> tuple[str, str]:
        """(message definition, its format) as stored with the channels; empty where none is."""
        for _i, c in self.channels:
            if c.definition:
                return c.definition, c.definition_format
        for _i, c in self.channels:  # a stored schema that is empty: a type without fields
            if c.definition_format:
                return "", c.definition_format
        return "", ""


def group_topics(storages: Sequence[Storage]) -> dict[str, LogTopic]:
    """Each topic of ``storages`` (split files and channels together) with the type most of its
    messages have: messages of another type on the same topic are skipped, and said so."""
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
        chosen = tuple((i, c) for i, c in chans if c.msgtype == msgtype)
        others = sorted(set(counts) - {msgtype})
        problem = f"also recorded as {', '.join(others)}; those messages are skipped" if others else None
        skipped = True
        serializations = {c.serialization for _i, c in chosen}
        if is_service_event(msgtype):
            problem = f"service event topic ({msgtype}); skipped"
        elif not msgtype:
            problem = "no schema (schemaless channel); skipped"
        elif serializations - {"cdr", "ros1"}:
            enc = ", ".join(sorted(serializations - {"cdr", "ros1"}))
            problem = f"message encoding {enc} is not ROS CDR; skipped"
        else:
            skipped = False
        topics[name] = LogTopic(name, msgtype, chosen, problem, skipped)
    return topics
