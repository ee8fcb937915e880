"""A sweep's grid file: which parameters of which stage take which values.

```yaml
grid:                                   # every combination is one point
  controller.eta: [0.0, 0.4, 0.8]       # any `ddr-replay control --set` key
  ekf.sensor.vo.covariance_scale: [1, 10, 100]
  ekf.process_noise.vx: [0.01, 0.05]    # or any key of scenario.native.with_ekf_changes
points:                                 # and/or points listed one by one
  - {fault: "vo:drop:20-35"}
rank: E_theta                           # the metric the summary ranks points by (lower is better)
```

Namespaces: ``ekf.*`` (the EKF configuration), ``controller.*`` (the re-simulated controller),
``metrics.*`` (window and error options), ``fault`` (one spec or a list, as ``ddr-replay ekf --fault``),
``simulate.*`` (for logs the simulator wrote: ``floor``, ``seed``, ``eta``, ``controller``, ``duration_s``,
``preset``, or any controller parameter such as ``simulate.k1``; the closed loop is run again with them).

In open loop (``controller.*``) only the re-simulated commands change: the tracking errors are the
logged run's. To see what a controller parameter does to the tracking, sweep it as ``simulate.*``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

from ddr_replay.checks import METRIC_OPTIONS
from ddr_replay.errors import ConfigError, did_you_mean

NAMESPACES = ("ekf", "controller", "metrics", "fault", "simulate")
SIMULATE_KEYS = ("floor", "seed", "eta", "controller", "duration_s", "preset")
METRIC_KEYS = tuple(METRIC_OPTIONS)  # the [metrics] keys a run configuration takes (checks.py)
TOP_KEYS = ("grid", "points", "rank")
MAX_POINTS = 100_000  # a grid's points are built in memory (and each is a task): bound them before building
# The metrics a sweep's rows carry (pipeline.sweeping.metric_row), which `rank` may name.
_SOURCES = ("fused", "wheel_odom", "lidar_odom", "visual_odom", "ground_truth", "imu")
RANKABLE = (
    "E_x",
    "E_y",
    "E_theta",
    "E_v",
    "E_omega",
    "along_track",
    "cross_track",
    "heading",
    "cmd_v_rmse",
    "cmd_omega_rmse",
    *(f"ape_{s}" for s in _SOURCES),
    *(f"yaw_rmse_{s}" for s in _SOURCES),
    "ekf_used",
    "ekf_rejected",
)


@dataclasses.dataclass(frozen=True)
class Grid:
    points: tuple[dict, ...]  # each: parameter name -> value
    rank: str | None = None
    source: str = ""

    @property
    def parameters(self) -> list[str]:
        names: list[str] = []
        for point in self.points:
            names += [n for n in point if n not in names]
        return names


def check_name(name: str, path: Path) -> None:
    head, _, rest = name.partition(".")
    if head not in NAMESPACES:
        raise ConfigError(
            f"grid: {name!r} names no stage; start it with one of {', '.join(NAMESPACES)}"
            + did_you_mean(head, NAMESPACES),
            path=path,
        )
    if head == "fault" and rest:
        raise ConfigError(f"grid: {name!r}: write fault (its values are fault specs)", path=path)
    if head != "fault" and not rest:
        raise ConfigError(
            f"grid: {name!r}: say which parameter, e.g. {head}.{'eta' if head == 'controller' else 'x'}", path=path
        )
    if head == "metrics" and rest not in METRIC_KEYS:
        raise ConfigError(f"grid: {name!r}: the metrics take {', '.join(METRIC_KEYS)}", path=path)


def _kind(value) -> str:
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "text"
    return "a list" if isinstance(value, list) else "a table"


def _one_kind_per_parameter(points: list[dict], path: Path) -> None:
    """One kind of value per parameter (null aside): '10' and 10 in one column is a typo, and the
    results table's column holds one type."""
    kinds: dict[str, dict[str, object]] = {}
    for point in points:
        for name, value in point.items():
            if value is not None:
                kind = "text" if name == "fault" and isinstance(value, list) else _kind(value)  # one spec or several
                kinds.setdefault(name, {}).setdefault(kind, value)
    for name, seen in kinds.items():
        if len(seen) > 1:
            shown = ", ".join(f"{v!r} is {k}" for k, v in seen.items())
            raise ConfigError(f"grid: {name}: values of different kinds ({shown}); give them one kind", path=path)


def grid_of(doc, path: Path) -> Grid:
    if not isinstance(doc, dict):
        raise ConfigError("a grid file has a `grid:` table of parameter: [values] (and/or `points:`)", path=path)
    for key in doc:
        if key not in TOP_KEYS:
            raise ConfigError(f"unknown key {key!r}{did_you_mean(key, TOP_KEYS)}", path=path)
    points: list[dict] = []
    grid = doc.get("grid") or {}
    if not isinstance(grid, dict):
        raise ConfigError("grid: a table of parameter: [values]", path=path)
    for name, values in grid.items():
        check_name(str(name), path)
        if not isinstance(values, list) or not values:
            raise ConfigError(f"grid: {name}: give a non-empty list of values", path=path)
    if grid:
        names = list(grid)
        count = math.prod(len(grid[n]) for n in names)
        if count > MAX_POINTS:
            raise ConfigError(
                f"grid: {' x '.join(str(len(grid[n])) for n in names)} values make {count} points, "
                f"more than the {MAX_POINTS} a sweep may have; split it",
                path=path,
            )
        points += [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(grid[n] for n in names))]
    listed = doc.get("points") or []
    if not isinstance(listed, list) or not all(isinstance(p, dict) for p in listed):
        raise ConfigError("points: a list of tables of parameter: value", path=path)
    if len(points) + len(listed) > MAX_POINTS:
        raise ConfigError(
            f"{len(points) + len(listed)} points, more than the {MAX_POINTS} a sweep may have; split it", path=path
        )
    for point in listed:
        for name in point:
            check_name(str(name), path)
        points.append(dict(point))
    if not points:
        raise ConfigError("no points: give a `grid:` table or a `points:` list", path=path)
    _one_kind_per_parameter(points, path)
    seen: dict[str, int] = {}
    for i, point in enumerate(points, 1):  # a repeated point was one task counted as two logs
        text = json.dumps(point, sort_keys=True, default=str)
        if text in seen:
            raise ConfigError(f"point {i} {text} repeats point {seen[text]}: give each point once", path=path)
        seen[text] = i
    rank = doc.get("rank")
    if rank is not None and not (isinstance(rank, str) and rank in RANKABLE):
        raise ConfigError(
            f"rank: {rank!r} is not a metric of a sweep's rows{did_you_mean(rank, RANKABLE, listing='metrics')}",
            path=path,
        )
    return Grid(points=tuple(points), rank=None if rank is None else str(rank), source=str(path))


def load_grid(path: str | Path) -> Grid:
    from ddr_replay.yamlio import load_config_file

    path = Path(path)
    return grid_of(load_config_file(path), path)


def split_point(point: dict) -> dict[str, dict]:
    """{namespace: {parameter: value}} of a point (``fault`` as {"fault": [specs]})."""
    parts: dict[str, dict] = {ns: {} for ns in NAMESPACES}
    for name, value in point.items():
        head, _, rest = name.partition(".")
        if head == "fault":
            specs = [] if value in (None, "", "none") else [value] if isinstance(value, str) else list(value)
            parts["fault"]["fault"] = specs
        else:
            parts[head][rest] = value
    return parts
