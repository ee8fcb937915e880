"""One library function per command. The CLI parses, calls one of these, and renders the result;
a notebook or script calls them directly (``from ddr_replay import pipeline``). The
names load on first use, so a command pays only for the modules it calls."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ddr_replay.pipeline.common import log_roles, parse_sets, parse_static_tf
    from ddr_replay.pipeline.controlling import (
        ControlResult,
        control,
        control_trace,
        controller_config,
        parse_reference,
        resimulate_log,
    )
    from ddr_replay.pipeline.fusion import STATE_SOURCES, ekf, state_stream
    from ddr_replay.pipeline.measuring import estimation_of, metrics, table, tracking_of
    from ddr_replay.pipeline.reading import EXPORT_FORMATS, export, info, info_many
    from ddr_replay.pipeline.running import RunConfig, load_run_config, replay, run_many, run_one
    from ddr_replay.pipeline.simulating import simulate
    from ddr_replay.pipeline.sweeping import sweep
    from ddr_replay.pipeline.views import figures, scene, scene_of, view

_HOME = {
    "log_roles": "common",
    "parse_sets": "common",
    "parse_static_tf": "common",
    "ControlResult": "controlling",
    "control": "controlling",
    "control_trace": "controlling",
    "controller_config": "controlling",
    "parse_reference": "controlling",
    "resimulate_log": "controlling",
    "STATE_SOURCES": "fusion",
    "ekf": "fusion",
    "state_stream": "fusion",
    "estimation_of": "measuring",
    "metrics": "measuring",
    "table": "measuring",
    "tracking_of": "measuring",
    "EXPORT_FORMATS": "reading",
    "export": "reading",
    "info": "reading",
    "info_many": "reading",
    "RunConfig": "running",
    "load_run_config": "running",
    "replay": "running",
    "run_many": "running",
    "run_one": "running",
    "simulate": "simulating",
    "sweep": "sweeping",
    "figures": "views",
    "scene": "views",
    "scene_of": "views",
    "view": "views",
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'ddr_replay.pipeline' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"ddr_replay.pipeline.{home}"), name)
    globals()[name] = value
    return value


__all__ = [
    "EXPORT_FORMATS",
    "STATE_SOURCES",
    "ControlResult",
    "RunConfig",
    "control",
    "control_trace",
    "controller_config",
    "ekf",
    "estimation_of",
    "export",
    "figures",
    "info",
    "info_many",
    "load_run_config",
    "log_roles",
    "metrics",
    "parse_reference",
    "parse_sets",
    "parse_static_tf",
    "replay",
    "resimulate_log",
    "run_many",
    "run_one",
    "scene",
    "scene_of",
    "simulate",
    "state_stream",
    "sweep",
    "table",
    "tracking_of",
    "view",
]
