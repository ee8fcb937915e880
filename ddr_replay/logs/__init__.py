"""Reading robot logs without a ROS install: the only importer of rosbags and mcap.

``open_log(path)`` detects the format (rosbag2 folder with sqlite3 or MCAP storage, a bare ``.db3`` or
``.mcap`` file, a plain MCAP file, a ROS 1 ``.bag``) and returns a ``Log``: its topics with counts,
types and decodability, problems found, and typed extraction of the common message types to
``ddr_replay.records``.
"""

from ddr_replay.logs.log import Log, ReadOptions, TopicInfo, open_log
from ddr_replay.logs.roles import ROLES, RoleMap, detect_roles
from ddr_replay.logs.tf import TransformBuffer

__all__ = [
    "ROLES",
    "Log",
    "ReadOptions",
    "RoleMap",
    "TopicInfo",
    "TransformBuffer",
    "detect_roles",
    "open_log",
]
