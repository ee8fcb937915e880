"""The prepared logs that make a ``ddr-replay tune`` trial cheap, and the worker's unit of work.

A ``PreparedLog`` is opened once and keeps what every replay of it reads again (the decoded sensor
series, the transforms, the ground-truth track), so a trial costs one preparation of the
measurements, one pass of the compiled filter and the objective (``estimation.tuning``):
``run_ekf`` itself runs on it, so a trial's filter is exactly the one ``ddr-replay ekf`` / ``run``
would run.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.estimation.tuning import NEEDS_TRUTH, innovation_consistency, innovation_nll

if TYPE_CHECKING:
    from ddr_replay.logs import ReadOptions
    from ddr_replay.logs.log import Log
    from ddr_replay.pipeline.tracks import Tracks

RPE_DELTA_M = 1.0


class CachedLog:
    """An open log whose decoded series and transforms are read once and then served from memory;
    everything else is the log's own."""

    def __init__(self, log) -> None:
        self._log = log
        self._series: dict = {}
        self._tf: dict = {}

    def __getattr__(self, name):
        return getattr(self._log, name)

    def read_many(self, topics, *, time: str = "header"):
        missing = [t for t in topics if (t, time) not in self._series]
        if missing:
            for topic, series in self._log.read_many(missing, time=time).items():
                self._series[(topic, time)] = series
        return {t: self._series[(t, time)] for t in topics}

    def read(self, topic: str, *, time: str = "header", bulk: bool = True):
        return self.read_many([topic], time=time)[topic]

    def transforms(self, *, time: str = "header", static_only: bool = False):
        key = (time, static_only)
        if key not in self._tf:
            self._tf[key] = self._log.transforms(time=time, static_only=static_only)
        return self._tf[key]


@dataclass(frozen=True)
class LogInputs:
    """How a trial reads and fuses a log, besides the EKF: what ``run`` takes for it on the command
    line (its reading options, time offsets included, roles, ground-truth topic, static transforms,
    lidar odometry from scans), so that ``run --ekf-config tuned_native.yaml`` with the same options
    repeats the tuned value."""

    options: ReadOptions | None = None
    roles: dict | None = None
    truth: str | None = None
    static_tfs: tuple[str, ...] = ()  # as --static-tf gives them
    scan_odom: bool = True

    def run_flags(self) -> str:
        """These inputs as ``run``'s options (with a leading space; empty where all are defaults)."""
        import shlex

        from ddr_replay.logs import ReadOptions

        o = self.options or ReadOptions()
        flags = [f"--distro {shlex.quote(o.distro)}"] if o.distro else []
        flags += [f"--msg-path {shlex.quote(str(p))}" for p in o.msg_paths]
        flags += ["--salvage"] if o.salvage else []
        flags += [f"--time-offset {shlex.quote(f'{t}={v:g}')}" for t, v in o.time_offsets]
        flags += [f"--role {shlex.quote(f'{r}={t}')}" for r, t in sorted((self.roles or {}).items())]
        flags += [f"--truth {shlex.quote(self.truth)}"] if self.truth else []
        flags += [f"--static-tf {shlex.quote(t)}" for t in self.static_tfs]
        flags += [] if self.scan_odom else ["--no-scan-odom"]
        return "".join(f" {f}" for f in flags)

    def key(self) -> str:
        """A stable text of everything here (the resume key of tune, the worker's cache key)."""
        import json

        from ddr_replay.pipeline.common import reading_key

        return json.dumps([*reading_key(self.options, self.roles), self.truth, list(self.static_tfs), self.scan_odom])


@dataclass
class PreparedLog:
    """One log, opened and kept for many replays (see the module)."""

    path: str
    log: Log  # the open Log
    cached: CachedLog
    roles: dict[str, str]
    truth: str | None  # the ground-truth topic, or None
    tracks: Tracks
    static_tfs: tuple = ()  # parsed (transforms.parse_static_tf)
    scan_odom: bool = True
    _scans: dict = field(default_factory=dict)  # lidar_from_scans' (roles, derived) by frames and use

    @staticmethod
    def open(path: str | Path, inputs: LogInputs = LogInputs()) -> PreparedLog:
        from ddr_replay.logs import open_log
        from ddr_replay.pipeline.common import log_roles, parse_static_tf
        from ddr_replay.pipeline.tracks import Tracks

        static_tfs = tuple(parse_static_tf(t) for t in inputs.static_tfs)  # refused before the log is opened
        log = open_log(Path(path), inputs.options)
        try:
            role_map = log_roles(log, roles=inputs.roles)
            gt = inputs.truth or role_map.get("ground_truth")
            if gt is not None and gt not in log.topic_names:
                raise UsageError(f"`truth` {gt}: the log {Path(path).name} has no such topic")
            tracks = Tracks(log, [gt])
            return PreparedLog(str(path), log, CachedLog(log), role_map, gt, tracks, static_tfs, inputs.scan_odom)
        except BaseException:
            log.close()
            raise

    def close(self) -> None:
        self.log.close()

    def inputs(self, cfg):
        """(roles, derived series) of a replay with ``cfg``: lidar odometry derived from the scans
        where the configuration fuses one and the log has none, as ``run`` and ``ekf`` do (so that
        ``run --ekf-config tuned_native.yaml`` repeats the tuned APE); derived once per frames, as a
        trial changes noise settings, not frames."""
        from ddr_replay.pipeline.scanning import lidar_from_scans

        wants = any(getattr(s, "topic", "") == "role:lidar_odom" for s in cfg.sensors)
        key = (cfg.base_link_frame, cfg.world, wants)
        if key not in self._scans:
            roles, derived, _info = lidar_from_scans(
                self.cached, cfg, self.roles, enabled=self.scan_odom, static_tfs=self.static_tfs
            )
            self._scans[key] = (roles, derived)
        return self._scans[key]

    def run(self, cfg):
        from ddr_replay.pipeline.estimating import run_ekf

        roles, derived = self.inputs(cfg)
        return run_ekf(self.cached, cfg, roles=roles, extra_series=derived, static_tfs=self.static_tfs)

    def ape(self, run) -> float:
        from ddr_replay.pipeline.measuring import estimation_of

        est = estimation_of(self.cached, self.roles, run, truth=self.truth, tracks=self.tracks)
        assert est is not None  # the trial's objectives that need a ground truth are refused without one
        return float(est["sources"]["fused"]["ape_translation_rmse"])

    def rpe(self, run) -> float:
        from ddr_replay.metrics.estimation import Trajectory
        from ddr_replay.metrics.evaluation import Settings, evaluate_rpe
        from ddr_replay.pipeline.measuring import _trajectory

        assert self.truth is not None  # the trial's objectives that need a ground truth are refused without one
        gt = _trajectory(self.tracks.get(self.truth))
        s = run.states()
        fused = Trajectory(s.t_ns, s.x, s.y, s.theta, None, None, s.z)
        settings = Settings(association="interpolate", delta=RPE_DELTA_M, delta_unit="m")
        return float(evaluate_rpe(gt.poses("ground truth"), fused.poses("estimate"), settings).errors.stats.rmse)

    def measure(self, cfg, objectives) -> dict[str, float]:
        """The objectives named (of OBJECTIVES) of one replay with ``cfg``; a filter that fails or
        diverges scores inf."""
        from ddr_replay.errors import DdrReplayError

        try:
            run = self.run(cfg)
        except DdrReplayError:
            raise
        except (FloatingPointError, np.linalg.LinAlgError, ValueError, ZeroDivisionError):
            return {name: math.inf for name in objectives}
        out = {}
        for name in objectives:
            if name in NEEDS_TRUTH and self.truth is None:
                out[name] = math.nan
                continue
            measures = {"ape": self.ape, "rpe": self.rpe, "nis": innovation_consistency, "nll": innovation_nll}
            value = measures[name](run)
            out[name] = value if math.isfinite(value) else math.inf
        return out


_PREPARED: OrderedDict = OrderedDict()
MAX_PREPARED = 4  # logs a worker process keeps open at once
# One task at a time in a process: a Dask worker runs tasks in threads (as many as its cores, unless
# started with --nthreads 1), and two of them on one prepared log (its open storage, its caches) or
# loading the compiled kernel at once crashed the interpreter (seen with LocalCluster(processes=False)).
_ONE_AT_A_TIME = threading.Lock()


def prepared(path: str, inputs: LogInputs = LogInputs()) -> PreparedLog:
    """The worker's prepared copy of a log (opened on first use and kept, a few at a time)."""
    key = (str(Path(path).resolve()), inputs.key())
    if key in _PREPARED:
        _PREPARED.move_to_end(key)
        return _PREPARED[key]
    entry = PreparedLog.open(path, inputs)
    _PREPARED[key] = entry
    while len(_PREPARED) > MAX_PREPARED:
        _PREPARED.popitem(last=False)[1].close()
    return entry


@dataclass(frozen=True)
class MeasureTask:
    """Many configurations (``changes`` to one base) measured on one log by one worker."""

    log: str
    base: dict  # the starting configuration's native mapping
    changes: tuple  # one dict of ``with_ekf_changes`` per configuration
    objectives: tuple[str, ...]
    inputs: LogInputs = LogInputs()


_BASES: OrderedDict = OrderedDict()


def _base(native: dict):
    import json

    from ddr_replay.scenario.native import from_mapping

    key = json.dumps(native, sort_keys=True, default=str)
    if key not in _BASES:
        _BASES[key] = from_mapping(native, Path("tune"), source="tune")
        while len(_BASES) > MAX_PREPARED:
            _BASES.popitem(last=False)
    return _BASES[key]


def measure_many(task: MeasureTask) -> list[dict[str, float]]:
    """The objectives of each configuration of ``task`` on its log (a worker's unit of work; one at a
    time per process, see ``_ONE_AT_A_TIME``)."""
    from ddr_replay.scenario.native import with_ekf_changes

    with _ONE_AT_A_TIME:
        log = prepared(task.log, task.inputs)
        base = _base(task.base)
        return [
            log.measure(with_ekf_changes(base, changes, where="tune") if changes else base, task.objectives)
            for changes in task.changes
        ]
