"""Writing logs: rosbag2 (sqlite3 or MCAP storage), plain MCAP files and ROS 1 bags.

Definitions are always embedded, so rosbags' AnyReader and mcap's reader open the files with no help
from this project. A scenario (a JSON object) goes into rosbag2's ``custom_data`` or, in plain MCAP,
into a metadata record; ``Log.scenario`` reads it back. Writing never touches an existing path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from ddr_replay.errors import OutputError
from ddr_replay.logs.log import SCENARIO_KEY
from ddr_replay.logs.storage.mcap_storage import SCENARIO_RECORD
from ddr_replay.logs.typesys import writer_typestore

STORAGES = ("sqlite3", "mcap", "mcap-file", "rosbag1")


class LogWriter:
    """``with LogWriter(path, storage="mcap") as w: w.write("/odom", t_ns, msg, "nav_msgs/msg/Odometry")``."""

    def __init__(
        self,
        path: str | Path,
        *,
        storage: str = "sqlite3",
        typestore=None,
        scenario: dict | None = None,
        custom_data: dict[str, str] | None = None,
        version: Literal[8, 9] = 9,
        compression: str = "none",
    ) -> None:
        if storage not in STORAGES:
            raise ValueError(f"storage {storage!r}: choose one of {', '.join(STORAGES)}")
        self.path = Path(path)
        if self.path.exists():
            raise OutputError("exists; not overwriting a log", path=self.path)
        self.storage = storage
        self.ts = typestore or writer_typestore("noetic" if storage == "rosbag1" else "humble")
        self.custom = dict(custom_data or {})
        if scenario is not None:
            self.custom[SCENARIO_KEY] = json.dumps(scenario, sort_keys=True)
        self.version = version
        if compression not in ("none", "zstd"):
            raise ValueError("compression: none or zstd")
        self.compression = compression  # zstd: MCAP chunks (both MCAP kinds), each message (sqlite3)
        self._conns: dict[str, object] = {}
        # rosbags' rosbag2 or rosbag1 Writer, or mcap's Writer, by storage: each method below takes the
        # one its storage opened, so the three (unrelated classes) share an untyped attribute.
        self._writer: Any = None

    def __enter__(self) -> LogWriter:
        if self.storage in ("sqlite3", "mcap"):
            from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

            plugin = StoragePlugin.SQLITE3 if self.storage == "sqlite3" else StoragePlugin.MCAP
            self._writer = Writer(self.path, version=self.version, storage_plugin=plugin)
            if self.compression == "zstd":
                mode = CompressionMode.MESSAGE if self.storage == "sqlite3" else CompressionMode.STORAGE
                self._writer.set_compression(mode, CompressionFormat.ZSTD)
            for k, v in self.custom.items():
                self._writer.set_custom_data(k, v)
            self._writer.open()
        elif self.storage == "rosbag1":
            from rosbags.rosbag1 import Writer as Writer1

            self._writer = Writer1(self.path)
            self._writer.open()
        else:
            from mcap.writer import CompressionType
            from mcap.writer import Writer as McapWriter

            self._file = self.path.open("wb")
            kind = CompressionType.ZSTD if self.compression == "zstd" else CompressionType.NONE
            self._writer = McapWriter(self._file, compression=kind)
            self._writer.start(profile="ros2", library="ddr-replay")
            for k, v in self.custom.items():
                if k == SCENARIO_KEY:
                    self._writer.add_metadata(SCENARIO_RECORD, {"json": v})
        return self

    def __exit__(self, *exc: object) -> None:
        if self.storage == "mcap-file":
            self._writer.finish()
            self._file.close()
        else:
            self._writer.close()

    def _connection(self, topic: str, msgtype: str):
        if topic in self._conns:
            return self._conns[topic]
        if self.storage in ("sqlite3", "mcap", "rosbag1"):
            conn = self._writer.add_connection(topic, msgtype, typestore=self.ts)
        else:
            msgdef, _digest = self.ts.generate_msgdef(msgtype, ros_version=2)
            schema = self._writer.register_schema(msgtype, "ros2msg", msgdef.encode())
            conn = self._writer.register_channel(topic, "cdr", schema)
        self._conns[topic] = conn
        return conn

    def serialize(self, message: object, msgtype: str) -> bytes:
        if self.storage == "rosbag1":
            return bytes(self.ts.serialize_ros1(message, msgtype))
        return bytes(self.ts.serialize_cdr(message, msgtype))

    def write(self, topic: str, log_ns: int, message: object, msgtype: str | None = None) -> None:
        msgtype = msgtype or message.__msgtype__  # type: ignore[attr-defined]
        self.write_raw(topic, log_ns, self.serialize(message, msgtype), msgtype)

    def write_raw(self, topic: str, log_ns: int, data: bytes, msgtype: str) -> None:
        conn = self._connection(topic, msgtype)
        if self.storage == "mcap-file":
            self._writer.add_message(conn, log_time=int(log_ns), data=data, publish_time=int(log_ns))
        else:
            self._writer.write(conn, int(log_ns), data)


def copy_with_topics(log, out: Path, extra: dict[str, tuple[str, list[tuple[int, object]]]]) -> dict:
    """A new rosbag2 (MCAP storage) log at ``out``: every topic of ``log`` that can be re-encoded as
    ROS 2 CDR (ROS 1 data is converted), plus ``extra`` topics: name -> (type, [(log_ns, message)]).
    The input is only read. Returns what was copied and what was skipped."""
    from ddr_replay.errors import TopicError

    copied, skipped = [], []
    with LogWriter(out, storage="mcap") as w:
        sources = []
        for topic in log.topic_names:
            try:
                decoder = log.decoder(topic)
            except TopicError as err:
                skipped.append(f"{topic}: {err.message}")
                continue
            sources.append((topic, decoder))
        streams = []
        ros2 = writer_typestore()  # ROS 1 data converts to CDR through the ROS 2 definition of its type
        for topic, decoder in sources:
            store = decoder.typestore
            if decoder.ros1:
                if decoder.msgtype not in ros2.fielddefs:
                    skipped.append(f"{topic}: {decoder.msgtype} has no ROS 2 definition to convert to")
                    continue
                store = ros2
            raw = log.read_raw(topic)
            msgdef, _ = store.generate_msgdef(decoder.msgtype, ros_version=2)
            conn = w._writer.add_connection(
                topic, decoder.msgtype, msgdef=msgdef, rihs01=store.hash_rihs01(decoder.msgtype)
            )
            data = raw.data
            if decoder.ros1:
                data = [bytes(store.ros1_to_cdr(d, decoder.msgtype)) for d in data]
            streams += [(int(t), conn, d) for t, d in zip(raw.log_ns.tolist(), data, strict=True)]
            copied.append(topic)
        for topic, (msgtype, messages) in extra.items():
            conn = w._connection(topic, msgtype)
            streams += [(int(t), conn, w.serialize(m, msgtype)) for t, m in messages]
            copied.append(topic)
        streams.sort(key=lambda s: s[0])
        for t, conn, d in streams:
            w._writer.write(conn, t, d)
    return {"topics": copied, "skipped": skipped}
