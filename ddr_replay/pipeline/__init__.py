"""One library function per command. The CLI parses, calls one of these, and renders the result;
a notebook or script calls them directly (``from ddr_replay import pipeline``)."""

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
