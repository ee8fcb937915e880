"""One library function per command. The CLI parses, calls one of these, and renders the result;
a notebook or script calls them directly (``from ddr_replay import pipeline``). The
names load on first use, so a command pays only for the modules it calls.

The CLI reaches the stages only through here: besides the commands, this names the stages'
parsers of option text and their closed choices (``parse_role_overrides``, ``parse_gate``,
``TABLE_FORMATS``, ...), each taken from the stage that owns it."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ddr_replay.batch.executors import SCHEDULER_ENV, check_scheduler
    from ddr_replay.estimation.replay import describe_drops
    from ddr_replay.estimation.tuning import OBJECTIVES as TUNE_OBJECTIVES
    from ddr_replay.logs import ReadOptions
    from ddr_replay.logs.detect import expand_logs
    from ddr_replay.logs.offsets import parse_offsets
    from ddr_replay.logs.roles import parse_role_overrides
    from ddr_replay.logs.typesys import check_distro
    from ddr_replay.metrics.evaluation import Settings as EvaluationSettings
    from ddr_replay.metrics.gates import GATED_METRICS, TABLE_METRICS, parse_gate
    from ddr_replay.metrics.table import FORMATS as TABLE_FORMATS
    from ddr_replay.metrics.table import render as render_table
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
    from ddr_replay.pipeline.scanning import scan_odom
    from ddr_replay.pipeline.simulating import simulate
    from ddr_replay.pipeline.sweeping import sweep
    from ddr_replay.pipeline.syncing import sync
    from ddr_replay.pipeline.tuning import tune
    from ddr_replay.pipeline.views import figures, scene, scene_of, view
    from ddr_replay.simulation.simulator import MAX_DURATION_S as MAX_SIMULATION_S

# name -> the pipeline module that defines it, or "package.module:name" for a stage's own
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
    "scan_odom": "scanning",
    "simulate": "simulating",
    "sweep": "sweeping",
    "sync": "syncing",
    "tune": "tuning",
    "figures": "views",
    "scene": "views",
    "scene_of": "views",
    "view": "views",
    # the stages' parsers and choices that the CLI applies to option text
    "ReadOptions": "ddr_replay.logs:ReadOptions",
    "check_distro": "ddr_replay.logs.typesys:check_distro",
    "parse_offsets": "ddr_replay.logs.offsets:parse_offsets",
    "parse_role_overrides": "ddr_replay.logs.roles:parse_role_overrides",
    "expand_logs": "ddr_replay.logs.detect:expand_logs",
    "describe_drops": "ddr_replay.estimation.replay:describe_drops",
    "TUNE_OBJECTIVES": "ddr_replay.estimation.tuning:OBJECTIVES",
    "EvaluationSettings": "ddr_replay.metrics.evaluation:Settings",
    "parse_gate": "ddr_replay.metrics.gates:parse_gate",
    "GATED_METRICS": "ddr_replay.metrics.gates:GATED_METRICS",
    "TABLE_METRICS": "ddr_replay.metrics.gates:TABLE_METRICS",
    "TABLE_FORMATS": "ddr_replay.metrics.table:FORMATS",
    "render_table": "ddr_replay.metrics.table:render",
    "SCHEDULER_ENV": "ddr_replay.batch.executors:SCHEDULER_ENV",
    "check_scheduler": "ddr_replay.batch.executors:check_scheduler",
    "MAX_SIMULATION_S": "ddr_replay.simulation.simulator:MAX_DURATION_S",
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'ddr_replay.pipeline' has no attribute {name!r}")
    module, _, attr = home.partition(":")
    value = getattr(importlib.import_module(module if attr else f"ddr_replay.pipeline.{home}"), attr or name)
    globals()[name] = value
    return value


__all__ = [
    "EXPORT_FORMATS",
    "GATED_METRICS",
    "MAX_SIMULATION_S",
    "SCHEDULER_ENV",
    "STATE_SOURCES",
    "TABLE_FORMATS",
    "TABLE_METRICS",
    "TUNE_OBJECTIVES",
    "ControlResult",
    "EvaluationSettings",
    "ReadOptions",
    "RunConfig",
    "check_distro",
    "check_scheduler",
    "control",
    "control_trace",
    "controller_config",
    "describe_drops",
    "ekf",
    "estimation_of",
    "expand_logs",
    "export",
    "figures",
    "info",
    "info_many",
    "load_run_config",
    "log_roles",
    "metrics",
    "parse_gate",
    "parse_offsets",
    "parse_reference",
    "parse_role_overrides",
    "parse_sets",
    "parse_static_tf",
    "render_table",
    "replay",
    "resimulate_log",
    "run_many",
    "run_one",
    "scan_odom",
    "scene",
    "scene_of",
    "simulate",
    "state_stream",
    "sweep",
    "sync",
    "table",
    "tracking_of",
    "tune",
    "view",
]
