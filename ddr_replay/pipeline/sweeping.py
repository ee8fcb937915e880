"""sweep: every (log, grid point) pair replayed as one independent task, into one tidy table.

A task is ``replay`` of ``ddr-replay run`` (EKF, controller re-simulation, metrics; no recording or
figures) with the point's parameters applied; for ``simulate.*`` parameters the log's closed loop is
first run again with them. Tasks run in local processes or on a Dask cluster
(``ddr_replay.batch.run_tasks``); each finished task is appended to ``tasks.jsonl`` at once, so a rerun
skips what is done, and a task that fails is recorded with its error without stopping the sweep.

DIR gets ``results.parquet`` (one row per task: log, the parameters, every metric), ``summary.md``
(points ranked by the mean of the rank metric over the logs), ``sweep.png`` (the rank metric against
each parameter) and ``tasks.jsonl``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ddr_replay.batch import Grid, TaskStore, load_grid, run_tasks, task_id
from ddr_replay.batch.grid import SIMULATE_KEYS, split_point
from ddr_replay.errors import ConfigError, DdrReplayError, OutputError, UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.outputs import atomic_path, is_ours, output_dir
from ddr_replay.pipeline.running import RunConfig, replay

TRACKING = ("E_x", "E_y", "E_theta", "E_v", "E_omega", "along_track", "cross_track", "heading")


@dataclasses.dataclass(frozen=True)
class SweepTask:
    id: str
    log: str
    point: dict
    base: RunConfig
    options: ReadOptions | None = None
    roles: dict | None = None


def _cell(value):
    """A parameter value as a table cell: lists and tables as JSON text (the table stays flat)."""
    return json.dumps(value) if isinstance(value, list | dict | tuple) else value


def metric_row(r) -> dict:
    """The flat metrics of one replay: Table I rows, command reconstruction, estimation, EKF counts."""
    row: dict = {}
    m = r.metrics
    for name in TRACKING:
        row[name] = m.get(name)
    if r.control is not None:
        err = r.control.summary["cmd_error"]
        row.update(cmd_v_rmse=err["v_rmse"], cmd_omega_rmse=err["omega_rmse"])
    for source, st in ((m.get("estimation") or {}).get("sources") or {}).items():
        row[f"ape_{source}"] = st["ape_translation_rmse"]
        row[f"yaw_rmse_{source}"] = st["yaw"]["rmse"]
    if r.ekf_run is not None:
        stats = r.ekf_run.sensor_stats()
        row["ekf_used"] = sum(s["used"] for s in stats.values())
        row["ekf_rejected"] = sum(s["rejected"] for s in stats.values())
    return row


def evaluate(task: SweepTask) -> dict:
    """One (log, point): its row of the results. Never raises: a failure is the row's ``error``."""
    start = time.perf_counter()
    row = {"task": task.id, "log": task.log, **{k: _cell(v) for k, v in task.point.items()}, "error": None}
    try:
        parts = split_point(task.point)
        cfg = dataclasses.replace(
            task.base,
            controller={**task.base.controller, **parts["controller"]},
            metrics={**task.base.metrics, **parts["metrics"]},
            faults=task.base.faults + tuple(parts["fault"].get("fault", ())),
        )
        with tempfile.TemporaryDirectory(prefix="ddr-sweep-") as tmp:
            path = Path(task.log)
            if parts["simulate"]:
                path = _resimulated(path, parts["simulate"], Path(tmp), task.options)
            with open_log(path, task.options) as log:
                r = replay(log, cfg, roles=task.roles, ekf_set=parts["ekf"])
                if task.options is not None and task.options.salvage:
                    row["salvaged"] = "; ".join(log.salvage_notes) or None
        if r.ekf_run is None:
            row["error"] = r.skipped[0]
        row["skipped"] = "; ".join(r.skipped) or None  # what the task could not compute, and why
        row.update(metric_row(r))
    except DdrReplayError as err:
        row["error"] = str(err)
    except Exception as err:  # a diverging filter or a bug in one task must not stop the sweep
        row["error"] = f"{type(err).__name__}: {err}"
    row["elapsed_s"] = round(time.perf_counter() - start, 4)
    return row


def _resimulated(path: Path, changes: dict, tmp: Path, options) -> Path:
    from ddr_replay.simulation import simulate
    from ddr_replay.simulation.simulator import config_of_scenario

    with open_log(path, options) as log:
        scenario = log.scenario
    if not scenario:
        raise ConfigError(
            "simulate.*: the log carries no scenario; only logs the simulator wrote can be run again in closed loop",
            path=path,
        )
    out = tmp / "resimulated"
    sim = config_of_scenario(scenario, **{k: v for k, v in changes.items() if k in SIMULATE_KEYS})
    gains = {k: v for k, v in changes.items() if k not in SIMULATE_KEYS}  # controller parameters, closed loop
    if gains:
        sim = dataclasses.replace(sim, controller_overrides={**sim.controller_overrides, **gains})
    simulate(sim, out)
    return out


def plan(
    logs: Sequence[Path], grid: Grid, base: RunConfig, *, options: ReadOptions | None = None, roles: dict | None = None
) -> list[SweepTask]:
    """Every (log, point) task; ids depend on the log (its files as they are now), the point, the base
    configuration and how the log is read (options, roles): a rerun that differs in any resumes nothing."""
    from ddr_replay.batch import log_identity
    from ddr_replay.logs.detect import recording_of
    from ddr_replay.pipeline.common import reading_key

    base_key = dataclasses.asdict(dataclasses.replace(base, source=""))
    reading = reading_key(options, roles)
    return [
        SweepTask(
            task_id(log_identity(recording_of(log)), point, base_key, reading), str(log), point, base, options, roles
        )
        for log in logs
        for point in grid.points
    ]


def check_grid(
    grid: Grid, logs: Sequence[Path], base: RunConfig, options: ReadOptions | None = None, roles: dict | None = None
) -> None:
    """Parameter names that cannot work are errors now, naming the grid file, not one per task later."""
    from ddr_replay.checks import metric_options
    from ddr_replay.estimation.faults import ALIASES as FAULT_ALIASES
    from ddr_replay.estimation.faults import check_sensors, parse_fault
    from ddr_replay.pipeline.common import log_roles
    from ddr_replay.pipeline.estimating import resolved_config
    from ddr_replay.pipeline.running import ekf_config_of
    from ddr_replay.records import ROLES
    from ddr_replay.scenario.controller_config import controller_preset, with_overrides
    from ddr_replay.scenario.native import with_ekf_changes

    scenario = None
    sensors: tuple | None = None  # what a fault may name on the first log: (sensor -> topic, roles, labels)
    for path in logs:  # the first log that opens; a damaged one is its tasks' error, not the sweep's
        try:
            with open_log(path, options) as log:
                scenario = log.scenario
                role_map = log_roles(log, roles=roles)
                _cfg, found, _notes = resolved_config(ekf_config_of(base, scenario), log, role_map)
                sensors = (
                    {x.name: t for _i, x, t in found},
                    role_map,
                    {x.label: x.name for _i, x, _t in found if x.label},
                )
            break
        except DdrReplayError:
            continue
    ekf_cfg = ekf_config_of(base, scenario)
    preset = base.controller_preset or (scenario or {}).get("preset") or "create3"
    for point in grid.points:
        parts = split_point(point)
        try:
            if parts["ekf"]:
                with_ekf_changes(ekf_cfg, parts["ekf"], where=grid.source)
            if parts["controller"]:
                with_overrides(controller_preset(preset), parts["controller"], where="grid")
            gains = {k: v for k, v in parts["simulate"].items() if k not in SIMULATE_KEYS}
            if gains:
                with_overrides(controller_preset(preset), gains, where="grid: simulate")
            settings = {k: v for k, v in parts["simulate"].items() if k in SIMULATE_KEYS}
            if settings and scenario:  # the closed loop's own settings (a floor, a duration), as simulate checks them
                from ddr_replay.simulation.simulator import config_of_scenario

                try:
                    config_of_scenario(scenario, **settings).check()
                except UsageError as err:
                    raise ConfigError(f"simulate.{err.message.lstrip('`').replace('`', '', 1)}") from None
            if parts["metrics"]:  # a NaN window bound would make every task's metrics NaN
                metric_options({**base.metrics, **parts["metrics"]}, where="grid: metrics")
            for spec in parts["fault"].get("fault", []):
                fault = parse_fault(spec)
                # resolved as the tasks resolve it; a role or alias may still name a topic only a task
                # derives (lidar odometry from scans), and a topic the task finds: those are theirs
                named = fault.sensor not in set(FAULT_ALIASES) | set(ROLES) and not fault.sensor.startswith("/")
                if sensors is not None and named:
                    check_sensors([fault], *sensors)
        except (ConfigError, UsageError) as err:
            raise ConfigError(err.message, path=grid.source) from None


def sweep(
    logs: Sequence[str | Path],
    grid: str | Path | Grid,
    out_dir: str | Path,
    *,
    base: RunConfig | None = None,
    workers: int | None = None,
    scheduler=None,
    retry_failed: bool = False,
    force: bool = False,
    options: ReadOptions | None = None,
    roles: dict | None = None,
    done: Callable[[dict], None] | None = None,
    planned: Callable[[int, int], None] | None = None,
) -> dict:
    """Run the sweep into ``out_dir`` (resuming what ``tasks.jsonl`` there records); returns a summary."""
    from ddr_replay.logs.detect import expand_logs

    base = base or RunConfig()
    if base.salvage and not (options is not None and options.salvage):  # a run's config.json read with --salvage
        options = dataclasses.replace(options or ReadOptions(), salvage=True)
    grid = grid if isinstance(grid, Grid) else load_grid(grid)
    paths, notes = expand_logs([Path(p) for p in logs])
    out = Path(out_dir)
    store_path = out / "tasks.jsonl"
    check_grid(grid, paths, base, options, roles)
    # tasks.jsonl stays on failure (it is what a rerun resumes); results and summary go
    with output_dir(out, inputs=[*logs, *paths], force=True, command="sweep", markers=("summary.md",)):
        if not force and not store_path.exists() and any(not is_ours(e.name) for e in out.iterdir()):
            raise OutputError(
                "output folder holds something else than a sweep; choose another or pass --force", path=out
            )
        store = TaskStore(store_path)
        if store.garbled:
            notes.append(f"{store_path}: {store.garbled} line(s) are no task's record; those tasks run again")
        tasks = plan(paths, grid, base, options=options, roles=roles)
        check_same_sweep(store, tasks, force, out)
        todo = [t for t in tasks if not store.done(t.id, retry_failed=retry_failed)]
        if planned:
            planned(len(tasks), len(todo))

        def finished(row: dict) -> None:
            store.add(row)
            if done:
                done(row)

        start = time.perf_counter()
        executor = (
            run_tasks(evaluate, todo, finished, workers=workers, scheduler=scheduler) if todo else "nothing to run"
        )
        elapsed = time.perf_counter() - start
        pairs = [(t.point, store.rows[t.id]) for t in tasks]
        rows = [row for _point, row in pairs]
        rank = grid.rank or default_rank(grid, rows)
        write_results(out, pairs, grid, rank)
        salvaged = sorted({r["log"] for r in rows if r.get("salvaged")})
        if salvaged:
            notes.append(
                f"{len(salvaged)} log(s) read with --salvage (damaged; what precedes the damage): "
                + ", ".join(salvaged)
            )
        return {
            "tasks": len(tasks),
            "ran": len(todo),
            "resumed": len(tasks) - len(todo),
            "failed": sum(1 for r in rows if r.get("error")),
            "first_error": next((f"{Path(r['log']).name}: {r['error']}" for r in rows if r.get("error")), None),
            "executor": executor,
            "elapsed_s": round(elapsed, 3),
            "rank": rank,
            "out_dir": str(out),
            "notes": notes,
            "ranking": ranked(pairs, rank),
        }


def check_same_sweep(store: TaskStore, tasks: Sequence[SweepTask], force: bool, out: Path) -> None:
    """A folder's sweep is resumed (or extended) by the same grid, logs and base configuration; another
    one would replace its results, which only ``force`` allows."""
    ids = {t.id for t in tasks}
    other = sum(1 for task in store.rows if task not in ids)
    if other and not force:
        raise OutputError(
            f"holds another sweep ({other} of its {len(store.rows)} tasks are not in this grid, "
            "with these logs as they are now, this configuration and these reading options); its results "
            "would be replaced: pass --force to replace them (tasks.jsonl keeps its rows), or choose another folder",
            path=out,
        )


def default_rank(grid: Grid, rows: list[dict]) -> str:
    """What the user most likely tunes for: the fused estimate's error against ground truth when only
    the EKF changes (and ground truth is there), else the heading tracking error."""
    only_ekf = all(n.startswith(("ekf.", "fault")) for n in grid.parameters)
    if only_ekf and any(r.get("ape_fused") is not None for r in rows):
        return "ape_fused"
    return "E_theta"


def ranked(pairs: list[tuple[dict, dict]], rank: str) -> list[dict]:
    """Points by the mean of ``rank`` over their logs (lower first); ``pairs``: (point, row) per task.
    A task that failed counts as failed; one that ran but could not compute that metric (a log shorter
    than the steady-state window, no ground truth) as ``unmeasured``."""
    by_point: dict[str, dict] = {}
    for point, row in pairs:
        entry = by_point.setdefault(
            json.dumps(point, sort_keys=True, default=str),
            {"point": point, "values": [], "failed": 0, "unmeasured": 0},
        )
        value = row.get(rank)
        if row.get("error"):
            entry["failed"] += 1
        elif not _finite(value):
            entry["unmeasured"] += 1
        else:
            entry["values"].append(value)
    out = [
        {
            "point": e["point"],
            "mean": sum(e["values"]) / len(e["values"]) if e["values"] else None,
            "logs": len(e["values"]),
            "failed": e["failed"],
            "unmeasured": e["unmeasured"],
        }
        for e in by_point.values()
    ]
    return sorted(out, key=lambda e: (e["mean"] is None, e["mean"] if e["mean"] is not None else 0.0))


def _finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def write_results(out: Path, pairs: list[tuple[dict, dict]], grid: Grid, rank: str) -> None:
    import pandas as pd

    rows = [row for _point, row in pairs]
    frame = pd.DataFrame(rows)
    with atomic_path(out / "results.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    order = ranked(pairs, rank)
    names = grid.parameters
    lines = [
        f"# ddr-replay sweep: {len(rows)} tasks ({len(order)} points, {len({r['log'] for r in rows})} logs)",
        "",
        f"Points ranked by the mean {rank} over the logs (lower is better); grid `{grid.source}`.",
        "",
        "| rank | " + " | ".join(f"`{n}`" for n in names) + f" | mean {rank} | logs | failed | without {rank} |",
        "|---|" + "---|" * len(names) + "---|---|---|---|",
    ]
    for i, entry in enumerate(order, 1):
        cells = [json.dumps(entry["point"][n]) if n in entry["point"] else "-" for n in names]
        mean = "-" if entry["mean"] is None else f"{entry['mean']:.4f}"
        counts = f"{entry['logs']} | {entry['failed']} | {entry['unmeasured']}"
        lines.append(f"| {i} | " + " | ".join(cells) + f" | {mean} | {counts} |")
    if any(n.startswith("controller.") for n in names):
        lines += [
            "",
            "In open loop (`controller.*`) only the re-simulated commands change (`cmd_*` in results.parquet); "
            "the tracking errors are the logged run's. Sweep `simulate.*` to see the closed loop.",
        ]
    salvaged = {r["log"]: r["salvaged"] for r in rows if r.get("salvaged")}
    if salvaged:
        lines += ["", "## Salvaged logs (read with --salvage)", ""] + [
            f"- `{Path(k).name}`: {v}" for k, v in salvaged.items()
        ]
    unmeasured = [r for r in rows if not r.get("error") and not _finite(r.get(rank))]
    if unmeasured:
        lines += ["", f"## Tasks without {rank}", ""] + [
            f"- `{Path(r['log']).name}` {r['task']}: {r.get('skipped') or 'not computed'}" for r in unmeasured
        ]
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines += ["", "## Failed tasks", ""] + [f"- `{Path(r['log']).name}` {r['task']}: {r['error']}" for r in failed]
    with atomic_path(out / "summary.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    from ddr_replay.viz.figures import write_sweep_figure

    write_sweep_figure(frame, names, rank, out / "sweep.png")
