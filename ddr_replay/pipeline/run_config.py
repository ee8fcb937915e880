"""The run configuration of ``run`` (and the base of ``sweep`` and ``tune``): its schema, RunConfig,
and its loader, which checks every key and value before anything is read.

A run configuration (``--config run.toml``; TOML, YAML or the ``config.json`` a run writes):

```toml
[run]
ekf_preset = "paper"            # or ekf_config = "ekf.yaml" (robot_localization or native); or an [ekf] table
controller_preset = "create3"   # default: the log's scenario
reference = "circle:0,0.5,0.5,0.5"   # default: the log's scenario (none: no tracking metrics);
                                     # "fit": a circle fitted to the path
truth = "/ground_truth"         # pose topic the estimation errors are taken against (default: the ground_truth role)
engine = "fast"
recording = true
figures = true
figure_format = "png"
static_tfs = ["base_link imu_link 0 0 0.1 0 0 0"]   # transforms the log lacks (as --static-tf)

[controller]                    # parameter overrides (as `ddr-replay control --set`)
eta = 0.4

[metrics]
steady_from = 10.0              # steady_to, laps, auto_window, velocity_error, alignment, association
```
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ddr_replay.checks import METRIC_OPTIONS
from ddr_replay.errors import ConfigError, DdrReplayError, did_you_mean

RUN_KEYS = {
    "ekf_preset",
    "ekf_config",
    "controller_preset",
    "reference",
    "truth",
    "engine",
    "recording",
    "figures",
    "figure_format",
    "faults",
    "salvage",
    "sync",
    "time_offsets",
    "scan_odom",
    "static_tfs",
}
METRIC_KEYS = set(METRIC_OPTIONS)  # one list of the metric options (checks.py), the grid's too
TOP_KEYS = {"run", "ekf", "controller", "metrics", "ddr_replay"}


@dataclasses.dataclass(frozen=True)
class RunConfig:
    ekf_config: str | None = None
    ekf_preset: str | None = None
    ekf_inline: dict | None = None  # a native [ekf] table
    controller_preset: str | None = None
    controller: dict = dataclasses.field(default_factory=dict)
    reference: str | None = None
    truth: str | None = None
    engine: str = "fast"
    metrics: dict = dataclasses.field(default_factory=dict)
    recording: bool = True
    figures: bool = True
    figure_format: str = "png"
    faults: tuple[str, ...] = ()  # what-if faults before fusion, as `ddr-replay ekf --fault`
    salvage: bool = False  # the log was read with --salvage (config.json says so, to repeat the run)
    sync: bool = False  # estimate the sensors' time offsets first (`ddr-replay sync`) and apply the observable ones
    time_offsets: tuple[tuple[str, float], ...] = ()  # (topic, s) as --time-offset; the command line's win
    scan_odom: bool = True  # no lidar odometry topic but a LaserScan one: derive it and fuse it (pipeline.scanning)
    static_tfs: tuple[str, ...] = ()  # "PARENT CHILD X Y Z ROLL PITCH YAW" the log lacks, as --static-tf
    source: str = ""


def _check(keys, valid: set[str], where: str, path: Path) -> None:
    for key in keys:
        if key not in valid:
            raise ConfigError(f"{where}: unknown key {key!r}{did_you_mean(key, valid)}", path=path)


def _faults(value, path: Path) -> tuple[str, ...]:
    from ddr_replay.estimation.faults import parse_fault

    specs = [value] if isinstance(value, str) else value
    if not isinstance(specs, list | tuple) or not all(isinstance(f, str) for f in specs):
        raise ConfigError('run.faults: a list of fault specs such as "vo:drop:20-35"', path=path)
    for spec in specs:
        parse_fault(spec)  # a bad spec is reported now, not in the middle of a run
    return tuple(specs)


def _typed(doc: dict, run: dict, metrics: dict, path: Path) -> None:
    """Every value of a run configuration of the right type and meaning, or a ConfigError naming it."""
    from ddr_replay.checks import choice, flag, metric_options, text
    from ddr_replay.pipeline.controlling import parse_reference
    from ddr_replay.scenario.controller_config import PRESETS, controller_preset, with_overrides

    for table in ("run", "ekf", "controller", "metrics"):
        if doc.get(table) is not None and not isinstance(doc[table], dict):
            raise ConfigError(f"[{table}] {doc[table]!r}: must be a table", path=path)
    for key in ("ekf_preset", "ekf_config", "truth", "reference"):
        if run.get(key) is not None:
            text(run[key], f"run.{key}", path=path)
    named = [
        n
        for n, given in (
            ("run.ekf_preset", run.get("ekf_preset") is not None),
            ("run.ekf_config", run.get("ekf_config") is not None),
            ("the [ekf] table", doc.get("ekf") is not None),
        )
        if given
    ]
    if len(named) > 1:
        raise ConfigError(f"{' and '.join(named)}: name one EKF (a preset, a file or an [ekf] table)", path=path)
    for key in ("recording", "figures", "salvage", "sync", "scan_odom"):
        if key in run:
            flag(run[key], f"run.{key}", path=path)
    if "engine" in run:
        choice(run["engine"], "run.engine", ("fast", "filterpy"), path=path)
    if "figure_format" in run:
        choice(run["figure_format"], "run.figure_format", ("png", "pdf"), path=path)
    if run.get("controller_preset") is not None:
        choice(run["controller_preset"], "run.controller_preset", tuple(PRESETS), path=path)
    if run.get("reference") is not None:
        try:
            parse_reference(run["reference"])
        except DdrReplayError as err:
            # its messages start with the parameter, `reference`: here the key run.reference
            raise ConfigError("run.reference" + err.message.removeprefix("`reference`"), path=path) from None
    if doc.get("controller"):
        try:
            with_overrides(
                controller_preset(run.get("controller_preset") or "create3"), doc["controller"], where="controller"
            )
        except ConfigError as err:
            raise ConfigError(err.message, path=path) from None
    metric_options(metrics, where="metrics", path=path)


def load_run_config(path: str | Path | None) -> RunConfig:
    if path is None:
        return RunConfig()
    from ddr_replay.yamlio import load_config_file

    path = Path(path)
    doc = load_config_file(path)
    if not isinstance(doc, dict):
        raise ConfigError("expected tables [run], [ekf], [controller], [metrics]", path=path)
    _check(doc, TOP_KEYS, "top level", path)
    run = doc.get("run") or {}
    _check(run, RUN_KEYS, "run", path)
    metrics = doc.get("metrics") or {}
    _check(metrics, METRIC_KEYS, "metrics", path)
    _typed(doc, run, metrics, path)
    ekf_config = run.get("ekf_config")
    if ekf_config is not None and not Path(ekf_config).is_absolute():
        ekf_config = str((path.parent / ekf_config).resolve())
    return RunConfig(
        ekf_config=ekf_config,
        ekf_preset=run.get("ekf_preset"),
        ekf_inline={"ekf": doc["ekf"]} if isinstance(doc.get("ekf"), dict) else None,
        controller_preset=run.get("controller_preset"),
        controller=dict(doc.get("controller") or {}),
        reference=run.get("reference"),
        truth=run.get("truth"),
        engine=str(run.get("engine", "fast")),
        metrics=dict(metrics),
        recording=bool(run.get("recording", True)),
        figures=bool(run.get("figures", True)),
        figure_format=str(run.get("figure_format", "png")),
        faults=_faults(run.get("faults", ()), path),
        salvage=bool(run.get("salvage", False)),
        sync=bool(run.get("sync", False)),
        time_offsets=_offsets(run.get("time_offsets"), path),
        scan_odom=bool(run.get("scan_odom", True)),
        static_tfs=_static_tfs(run.get("static_tfs", ()), path),
        source=str(path),
    )


def _static_tfs(value, path: Path) -> tuple[str, ...]:
    from ddr_replay.pipeline.common import parse_static_tf

    specs = [value] if isinstance(value, str) else value
    if not isinstance(specs, list | tuple) or not all(isinstance(s, str) for s in specs):
        raise ConfigError('run.static_tfs: a list such as ["base_link imu_link 0 0 0.1 0 0 0"]', path=path)
    for spec in specs:
        try:
            parse_static_tf(spec)  # a bad transform is reported now, not after the log is read
        except DdrReplayError as err:
            raise ConfigError("run.static_tfs" + err.message.removeprefix("`static_tfs`"), path=path) from None
    return tuple(specs)


def _offsets(value, path: Path) -> tuple[tuple[str, float], ...]:
    from ddr_replay.logs.offsets import offsets_of

    return offsets_of(value, "run.time_offsets", path)
