"""Rooms the simulated lidar sees: walls (line segments) and boxes (rotated rectangles), in ``odom``.

The robot starts at the origin facing +x; the circle runs through it (centre (0, r)), the figure
eight is centred on it. Built-in rooms leave every preset's path (the bumperbot's circle has
r = 1 m) at least ``CLEARANCE`` from every wall and box. A room of one's own is a small YAML (or
JSON / TOML) file::

    walls: [[x1, y1, x2, y2], ...]       # segments, m
    boxes: [[cx, cy, w, h, yaw], ...]    # centre, size (m), yaw (rad)

loaded with the project's safe loader and checked (finite numbers, at most ``MAX_SEGMENTS`` walls
and ``MAX_BOXES`` boxes, non-degenerate, one-line errors). The scenario records the room's walls and
boxes, so a log says what its scans saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddr_replay.errors import ConfigError
from ddr_replay.simulation.lidar import Room, cast

MAX_SEGMENTS = 1000
MAX_BOXES = 500
MAX_COORD = 1000.0  # m
CLEARANCE = 0.25  # m between the path and anything (the robot's radius, 0.17 m, and a margin)


@dataclass(frozen=True)
class RoomSpec:
    name: str
    walls: tuple[tuple[float, float, float, float], ...] = ()
    boxes: tuple[tuple[float, float, float, float, float], ...] = ()

    def room(self) -> Room:
        parts = [np.asarray(self.walls, float).reshape(-1, 4)]
        for cx, cy, w, h, yaw in self.boxes:
            c, s = math.cos(yaw), math.sin(yaw)
            corners = [
                (cx + c * dx - s * dy, cy + s * dx + c * dy)
                for dx, dy in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))
            ]
            parts.append(Room.polygon(corners))
        return Room.of(*parts)

    def to_json(self) -> dict:
        return {"name": self.name, "walls": [list(w) for w in self.walls], "boxes": [list(b) for b in self.boxes]}


def _rectangle(x0: float, y0: float, x1: float, y1: float) -> tuple[tuple[float, float, float, float], ...]:
    return ((x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0))


ROOMS = {
    # a 6.5 x 6 m lab: a table, cabinets, a pillar, a crate, a doorway recess
    "lab": RoomSpec(
        "lab",
        walls=(
            *_rectangle(-3.0, -2.0, 3.5, 4.0)[:3],
            (-3.0, 4.0, -3.0, 1.8),
            (-3.0, 0.9, -3.0, -2.0),
            (-3.0, 1.8, -3.6, 1.8),
            (-3.6, 1.8, -3.6, 0.9),
            (-3.6, 0.9, -3.0, 0.9),
        ),
        boxes=(
            (2.6, 3.2, 1.2, 0.7, 0.0),
            (-2.4, -1.5, 0.8, 0.5, 0.0),
            (2.4, -1.2, 0.3, 0.3, 0.0),
            (-1.8, 3.3, 0.5, 0.5, 0.6),
            (3.1, 1.0, 0.4, 1.0, 0.0),
        ),
    ),
    # a 3.6 m wide, 20 m long corridor with two door recesses and a bench: weakly constrained along x
    "corridor": RoomSpec(
        "corridor",
        walls=(
            (-10.0, -0.8, 2.0, -0.8),
            (2.0, -0.8, 2.0, -1.3),
            (2.0, -1.3, 3.0, -1.3),
            (3.0, -1.3, 3.0, -0.8),
            (3.0, -0.8, 10.0, -0.8),
            (10.0, -0.8, 10.0, 2.8),
            (10.0, 2.8, -4.0, 2.8),
            (-4.0, 2.8, -4.0, 3.3),
            (-4.0, 3.3, -5.0, 3.3),
            (-5.0, 3.3, -5.0, 2.8),
            (-5.0, 2.8, -10.0, 2.8),
            (-10.0, 2.8, -10.0, -0.8),
        ),
        boxes=((5.5, 2.55, 1.5, 0.4, 0.0),),
    ),
    # a 5.5 x 5.5 m store room with crates all round the path
    "cluttered": RoomSpec(
        "cluttered",
        walls=_rectangle(-2.5, -2.0, 3.0, 3.5),
        boxes=(
            (-1.7, -1.3, 0.6, 0.6, 0.3),
            (1.7, -1.2, 0.5, 0.8, -0.2),
            (2.3, 1.0, 0.4, 0.4, 0.0),
            (1.8, 2.7, 0.8, 0.5, 0.5),
            (-0.2, 2.9, 0.6, 0.4, 0.0),
            (-1.8, 2.5, 0.5, 0.5, 0.8),
            (-2.0, 0.8, 0.4, 0.9, 0.0),
            (0.3, -1.5, 0.4, 0.4, 0.7),
            (-1.45, 1.0, 0.2, 0.2, 0.0),
            (1.5, 0.9, 0.2, 0.2, 0.0),
        ),
    ),
}


def _rows(doc: dict, key: str, width: int, limit: int, where: str) -> tuple:
    items = doc.get(key, [])
    if not isinstance(items, list):
        raise ConfigError(f"{where}: {key} must be a list of [{width} numbers]")
    if len(items) > limit:
        raise ConfigError(f"{where}: {len(items)} {key}, more than the {limit} allowed")
    out = []
    for i, row in enumerate(items):
        if (
            not isinstance(row, list | tuple)
            or len(row) != width
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in row)
        ):
            raise ConfigError(f"{where}: {key}[{i}] must be [{width} numbers], not {row!r}"[:200])
        vals = tuple(float(v) for v in row)
        if not all(math.isfinite(v) and abs(v) <= MAX_COORD for v in vals):
            raise ConfigError(f"{where}: {key}[{i}] {list(vals)}: numbers must be finite, within +-{MAX_COORD:g}")
        out.append(vals)
    return tuple(out)


def room_of_mapping(doc, name: str, where: str = "room") -> RoomSpec:
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: must be a mapping with walls and/or boxes")
    unknown = set(doc) - {"walls", "boxes", "name"}
    if unknown:
        raise ConfigError(f"{where}: unknown key {sorted(unknown)[0]!r} (walls, boxes)")
    walls = _rows(doc, "walls", 4, MAX_SEGMENTS, where)
    boxes = _rows(doc, "boxes", 5, MAX_BOXES, where)
    for i, (x0, y0, x1, y1) in enumerate(walls):
        if math.hypot(x1 - x0, y1 - y0) < 1e-6:
            raise ConfigError(f"{where}: walls[{i}] has no length")
    for i, b in enumerate(boxes):
        if b[2] <= 0 or b[3] <= 0:
            raise ConfigError(f"{where}: boxes[{i}] needs a positive width and height")
    if not walls and not boxes:
        raise ConfigError(f"{where}: no walls and no boxes")
    return RoomSpec(str(doc.get("name", name))[:100], walls, boxes)


def load_room(room: str | RoomSpec) -> RoomSpec:
    """A built-in room by name, or a room file."""
    if isinstance(room, RoomSpec):
        return room
    if room in ROOMS:
        return ROOMS[room]
    path = Path(room)
    if not path.suffix and not path.exists():
        raise ConfigError(f"`room` {room!r}: choose one of {', '.join(ROOMS)} or give a room file (.yaml)")
    from ddr_replay.yamlio import load_config_file

    return room_of_mapping(load_config_file(path), path.stem, where=f"room file {path}")


def path_distance(segments: np.ndarray, points: np.ndarray) -> float:
    """The smallest distance from ``points`` (n, 2) to any segment."""
    p = segments[:, :2]
    e = segments[:, 2:] - p
    ll = np.maximum(np.sum(e * e, axis=1), 1e-18)
    w = points[:, None, :] - p[None]
    u = np.clip(np.sum(w * e[None], axis=2) / ll[None], 0.0, 1.0)
    d = w - u[..., None] * e[None]
    return float(np.sqrt(np.min(np.sum(d * d, axis=2))))


def check_fits(spec: RoomSpec, path_xy: np.ndarray, range_max: float, where: str = "`room`") -> None:
    """The path stays ``CLEARANCE`` from every wall and box, and the room encloses its start (every
    direction from it meets a wall within the lidar's range): one-line errors otherwise."""
    segs = spec.room().segments
    d = path_distance(segs, path_xy)
    if d < CLEARANCE:
        raise ConfigError(
            f"{where} {spec.name}: the robot's path comes within {d:.2f} m of a wall or box "
            f"(at least {CLEARANCE} m needed); make the room larger"
        )
    angles = np.linspace(-math.pi, math.pi, 72, endpoint=False)
    if not np.all(np.isfinite(cast(segs, path_xy[0], angles, range_max))):
        raise ConfigError(
            f"{where} {spec.name}: the room does not enclose the start within the lidar's "
            f"{range_max:g} m (some directions see no wall)"
        )
