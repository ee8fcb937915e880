"""Writing logs: rosbag2 (sqlite3 or MCAP storage), plain MCAP files and ROS 1 bags.

Definitions are always embedded, so rosbags' AnyReader and mcap's reader open the files with no help
from this project. A scenario (a JSON object) goes into rosbag2's ``custom_data`` or, in plain MCAP,
into a metadata record; ``Log.scenario`` reads it back. Writing never touches an existing path.
"""

from __future__ import annotations

import json
from pathlib import Path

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
        version: int = 9,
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
        self._conns: dict[str, object] = {}
        self._writer = None

    def __enter__(self) -> LogWriter:
        if self.storage in ("sqlite3", "mcap"):
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.SQLITE3 if self.storage == "sqlite3" else StoragePlugin.MCAP
            self._writer = Writer(self.path, version=self.version, storage_plugin=plugin)
            for k, v in self.custom.items():
                self._writer.set_custom_data(k, v)
            self._writer.open()
        elif self.storage == "rosbag1":
            from rosbags.rosbag1 import Writer as Writer1

            self._writer = Writer1(self.path)
            self._writer.open()
        else:
            from mcap.writer import Writer as McapWriter

            self._file = self.path.open("wb")
            self._writer = McapWriter(self._file)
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
