"""Sensor roles: which topic is the wheel odometry, the IMU, the lidar odometry, ...

A profile lists the names a robot uses; what no profile names is guessed from types and names; and the
user has the last word (``--role wheel_odom=/my/odom``). Profile names also match under a namespace
(``/robot1/odom`` for ``/odom``), as a TurtleBot 4 republishes the Create3's topics.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from ddr_replay.errors import UsageError, did_you_mean
from ddr_replay.records import ROLES, RoleMap  # defined below every stage; re-exported

ODOMETRY = "nav_msgs/msg/Odometry"
POSES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped")
TWISTS = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")

# Types each role accepts.
ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "wheel_odom": (ODOMETRY,),
    "imu": ("sensor_msgs/msg/Imu",),
    "lidar_odom": (ODOMETRY, *POSES),
    "visual_odom": (ODOMETRY, *POSES),
    "cmd_vel": TWISTS,
    "ground_truth": (ODOMETRY, *POSES),
    "wheel_vels": ("irobot_create_msgs/msg/WheelVels",),
}


@dataclass(frozen=True)
class Profile:
    name: str
    topics: Mapping[str, tuple[str, ...]]  # role -> candidate names, first present wins


PROFILES = {
    "create3": Profile(
        "create3",
        {
            "wheel_odom": ("/odom",),
            "imu": ("/imu",),
            "cmd_vel": ("/cmd_vel", "/cmd_vel_stamped"),
            "wheel_vels": ("/wheel_vels",),
            "lidar_odom": ("/odom_rf2o", "/lidar_odom", "/odom_lidar", "/laser_odom"),
            "visual_odom": ("/visual_odom", "/vo", "/odom_vo", "/orb_slam3/odom", "/orb_slam3/pose"),
            "ground_truth": ("/ground_truth", "/ground_truth/odom", "/ground_truth/pose"),
        },
    ),
}
DEFAULT_PROFILE = "create3"

# Name hints for guessing; checked on the topic name's words.
_HINTS: dict[str, tuple[str, ...]] = {
    "ground_truth": ("ground_truth", "groundtruth", "gt", "mocap", "vicon", "optitrack", "truth"),
    "lidar_odom": ("rf2o", "lidar", "laser", "scan", "icp", "plicp", "lio", "loam"),
    "visual_odom": ("vo", "visual", "vio", "orb", "orb_slam3", "slam", "camera", "stereo", "vslam", "svo"),
    "cmd_vel": ("cmd_vel", "cmd", "command"),
    "imu": ("imu",),
    "wheel_odom": ("odom", "odometry", "wheel"),
}
_NOT_WHEEL = ("filtered", "ekf", "fused", "global", "map", "amcl")


def parse_role_overrides(items: Iterable[str]) -> dict[str, str]:
    """``["wheel_odom=/odom", ...]`` -> dict, with a clear error for a bad item or an unknown role."""
    out = {}
    for item in items:
        role, sep, topic = item.partition("=")
        role, topic = role.strip(), topic.strip()
        if not sep or not role or not topic:
            raise UsageError(f"`roles` {item!r}: write ROLE=TOPIC, e.g. wheel_odom=/odom")
        check_role(role)
        out[role] = topic
    return out


def check_role(role: str) -> None:
    if role not in ROLES:
        raise UsageError(f"`roles` {role!r}: unknown role{did_you_mean(role, ROLES, listing='roles')}")


def _words(topic: str) -> set[str]:
    parts = [p for p in re.split(r"[/_\-.]", topic.lower()) if p]
    words = set(parts)
    joined = topic.lower().strip("/")
    for hint in ("ground_truth", "cmd_vel", "orb_slam3"):
        if hint in joined:
            words.add(hint)
    return words


def _matches(topic: str, candidate: str) -> bool:
    return topic == candidate or (topic.endswith(candidate) and topic[: -len(candidate)].count("/") >= 1)


def detect_roles(
    topics: Mapping[str, str],
    *,
    profile: str | None = DEFAULT_PROFILE,
    overrides: Mapping[str, str] | None = None,
) -> RoleMap:
    """Assign roles for ``topics`` (name -> message type). Each topic takes at most one role."""
    overrides = dict(overrides or {})
    chosen: dict[str, str] = {}
    how: dict[str, str] = {}
    for role, topic in overrides.items():
        check_role(role)
        if topic not in topics:
            raise UsageError(f"`roles` {role}={topic}: the log has no topic {topic}")
        if topics[topic] not in ROLE_TYPES[role]:
            raise UsageError(
                f"`roles` {role}={topic}: {topic} is {topics[topic]}, the role takes {', '.join(ROLE_TYPES[role])}"
            )
        chosen[role], how[role] = topic, "user"
    taken = set(chosen.values())

    if profile:
        if profile not in PROFILES:
            raise UsageError(f"unknown profile {profile!r} (profiles: {', '.join(PROFILES)})")
        for role, candidates in PROFILES[profile].topics.items():
            if role in chosen:
                continue
            for candidate in candidates:
                hits = sorted(
                    t for t in topics if _matches(t, candidate) and t not in taken and topics[t] in ROLE_TYPES[role]
                )
                if hits:
                    chosen[role], how[role] = hits[0], f"profile {profile}"
                    taken.add(hits[0])
                    break

    # Guesses, most specific roles first so that "/odom_rf2o" is lidar before it is wheel odometry.
    for role in ("ground_truth", "lidar_odom", "visual_odom", "cmd_vel", "imu", "wheel_vels", "wheel_odom"):
        if role in chosen:
            continue
        fits = [t for t in sorted(topics) if t not in taken and topics[t] in ROLE_TYPES[role]]
        if role == "wheel_odom":
            fits = [
                t
                for t in fits
                if not (_words(t) & set(_NOT_WHEEL))
                and not any(_words(t) & set(_HINTS[r]) for r in ("ground_truth", "lidar_odom", "visual_odom"))
            ]
        hinted = [t for t in fits if _words(t) & set(_HINTS.get(role, ()))]
        pick = None
        if hinted:
            pick = min(hinted, key=lambda t: (t.count("/"), len(t), t))
        elif role in ("imu", "wheel_vels") and len(fits) == 1:
            pick = fits[0]  # the only IMU of the log is the IMU
        if pick:
            chosen[role], how[role] = pick, "guessed"
            taken.add(pick)
    ordered = {r: chosen[r] for r in ROLES if r in chosen}
    return RoleMap(ordered, {r: how[r] for r in ordered})
