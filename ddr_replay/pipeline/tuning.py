"""tune: the EKF's noise settings searched offline (``batch.tuning``), written as a robot_localization
parameter file and as a native one.

Every trial is one configuration measured on every training log (``pipeline.trials``, the objectives
``estimation.tuning``'s); the objective is the mean over them. Trials run in batches through the batch layer's
workers (this process, local processes, or Dask), each worker keeping the logs it prepared open, and each
finished (trial, log) is appended to ``tasks.jsonl`` so that a rerun with the same settings resumes:
the seeded sampler asks the same points again and the recorded ones are not re-evaluated.

Default parameters: with ground truth (``ape``, ``rpe``) the process noise of the fused states
and every sensor's covariance scale; for the innovation objectives (``nis``, ``nll``) the sensor
covariance scales only, the process noise staying as configured: innovations fix the sum
H P H^T + R, in which process noise and measurement noise trade against each other, but not each.
The default objective is ``ape`` where every training log has ground truth, else ``nis``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ddr_replay.batch import TaskStore, log_identity, task_id
from ddr_replay.batch.pool import TaskPool
from ddr_replay.batch.tuning import best, changes_of, default_params, parse_params, search
from ddr_replay.errors import OutputError, UsageError
from ddr_replay.estimation.tuning import NEEDS_TRUTH, OBJECTIVES
from ddr_replay.logs.detect import recording_of
from ddr_replay.outputs import atomic_path, is_ours, output_dir
from ddr_replay.pipeline.trials import LogInputs, MeasureTask, measure_many

FILES = ("tuned.yaml", "tuned_native.yaml", "report.md", "trials.parquet", "convergence.png")


def _base_config(ekf_config, ekf_preset, first_log, options):
    from ddr_replay.logs import open_log
    from ddr_replay.pipeline.running import RunConfig, ekf_config_of
    from ddr_replay.scenario.loader import chosen_ekf_config

    if ekf_config is not None or ekf_preset is not None:
        return chosen_ekf_config(ekf_config, ekf_preset)
    with open_log(first_log, options) as log:
        return ekf_config_of(RunConfig(), log.scenario)


def _survey(paths, cfg, inputs: LogInputs):
    """Per log: its ground-truth topic (or None), the sensors it feeds (name -> topic), their
    resolved configuration, and the states they measure."""
    from ddr_replay.pipeline.estimating import resolved_config
    from ddr_replay.pipeline.trials import PreparedLog

    out = []
    for path in paths:
        log = PreparedLog.open(path, inputs)
        try:
            resolved, found, _notes = resolved_config(cfg, log.log, *log.inputs(cfg))
            topics = {i: t for i, _s, t in found}  # by sensor index: an "auto" sensor's name changes with its kind
            fused = set()
            for _i, s, _t in found:
                names = [n for n, on in zip(_STATES, s.update_vector, strict=True) if on]
                if s.differential:  # a differential pose is fused as the velocity it implies
                    names = [
                        {"x": "vx", "y": "vy", "z": "vz", "roll": "vroll", "pitch": "vpitch", "yaw": "vyaw"}.get(n, n)
                        for n in names
                    ]
                fused.update(names)
            out.append({"log": str(path), "truth": log.truth, "topics": topics, "resolved": resolved, "fused": fused})
        finally:
            log.close()
    return out


from ddr_replay.scenario.ekf_config import STATE_NAMES as _STATES  # noqa: E402


def tune(
    logs: Sequence[str | Path],
    out_dir: str | Path,
    *,
    truth: str | None = None,
    ekf_config=None,
    ekf_preset: str | None = None,
    params: Sequence[str] = (),
    objective: str | None = None,
    trials: int = 100,
    seed: int = 0,
    workers: int | None = None,
    scheduler=None,
    holdout: Sequence[str | Path] = (),
    force: bool = False,
    options=None,
    roles: dict | None = None,
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
    done: Callable[[dict], None] | None = None,
) -> dict:
    from ddr_replay.logs.detect import expand_logs
    from ddr_replay.scenario.native import to_native, with_ekf_changes

    if objective is not None and objective not in OBJECTIVES:
        raise UsageError(f"`objective` {objective!r}: choose {', '.join(OBJECTIVES)}")
    if not 1 <= trials <= 100_000:
        raise UsageError(f"`trials` {trials}: from 1 to 100000")
    paths, notes = expand_logs([Path(p) for p in logs])
    held, held_notes = expand_logs([Path(p) for p in holdout]) if holdout else ([], [])
    notes += held_notes
    train_set = {recording_of(p) for p in paths}
    if any(recording_of(p) in train_set for p in held):
        raise UsageError("`holdout`: a hold-out log is also a training log; hold-out logs are never used to choose")
    base_cfg = _base_config(ekf_config, ekf_preset, paths[0], options)
    native = to_native(base_cfg)
    inputs = LogInputs(options, roles, truth, tuple(static_tfs), scan_odom)
    survey = _survey(paths, base_cfg, inputs)
    held_survey = _survey(held, base_cfg, inputs)
    with_truth = all(s["truth"] for s in survey)
    objective = objective or ("ape" if with_truth else "nis")
    if objective in NEEDS_TRUTH and not with_truth:
        missing = next(s["log"] for s in survey if not s["truth"])
        raise UsageError(
            f"`objective` {objective} needs ground truth, and {Path(missing).name} has none: name a pose "
            "topic with `truth` TOPIC, or tune without it: `objective` nis (or nll)"
        )
    unjudged = [s["log"] for s in held_survey if objective in NEEDS_TRUTH and not s["truth"]]
    if unjudged:  # its before and after would be blanks: a hold-out that says nothing
        raise UsageError(
            f"`holdout` {Path(unjudged[0]).name}: no ground truth to measure `objective` {objective} on; name "
            "a pose topic with `truth` TOPIC, or hold out a log that has one"
        )
    sensors = [s["name"] for i, s in enumerate(native["ekf"]["sensor"]) if any(i in v["topics"] for v in survey)]
    if params:
        space = parse_params(params, native)
    else:
        fused = set().union(*(s["fused"] for s in survey))
        space = default_params(native, fused, sensors)
        if objective not in NEEDS_TRUTH:
            space = [p for p in space if p.kind == "covariance_scale"]
    out = Path(out_dir)
    store_path = out / "tasks.jsonl"
    # what decides a trial's value, reading and fusing included: a rerun that differs in any resumes nothing
    key = task_id(
        [log_identity(recording_of(p)) for p in paths],  # the files as they are: a log replaced resumes nothing
        native,
        [dataclasses.astuple(p) for p in space],
        objective,
        seed,
        inputs.key(),
    )
    with output_dir(out, inputs=[*logs, *paths, *holdout, *held], force=True, command="tune", markers=("report.md",)):
        if not force and not store_path.exists() and any(not is_ours(e.name) for e in out.iterdir()):
            raise OutputError(
                "output folder holds something else than a tune; choose another or pass `force`", path=out
            )
        store = TaskStore(store_path)
        other = sum(1 for r in store.rows.values() if r.get("key") != key)
        if other and not force:
            raise OutputError(
                f"holds another tune ({other} recorded evaluations with other logs, settings or seed); "
                "pass `force` to tune anew here, or choose another folder",
                path=out,
            )
        start = time.perf_counter()
        evaluated = [0]
        with TaskPool(workers, scheduler) as pool:

            def measure(
                points: list[dict], logs_: Sequence, objectives: tuple[str, ...], record: bool
            ) -> list[list[dict]]:
                """Per point, per log: the objectives (from the store where recorded)."""
                table: list[list[Any]] = [[None] * len(logs_) for _ in points]  # every cell is filled below
                todo: dict[int, list[int]] = {}
                for i, point in enumerate(points):
                    for j, log in enumerate(logs_):
                        row = store.rows.get(_row_id(key, log, point)) if record else None
                        if row is not None and row.get("key") == key:
                            table[i][j] = {objective: row["objective"]}
                        else:
                            todo.setdefault(j, []).append(i)
                tasks, where = [], []
                per = max(1, math.ceil(len(points) / max(1, pool.workers // max(1, len(todo)))))
                for j, rows in todo.items():
                    for k in range(0, len(rows), per):
                        chunk = rows[k : k + per]
                        tasks.append(
                            MeasureTask(
                                str(logs_[j]),
                                native,
                                tuple(changes_of(space, points[i], native) for i in chunk),
                                objectives,
                                inputs,
                            )
                        )
                        where.append((j, chunk))
                for (j, chunk), results in zip(where, pool.map(measure_many, tasks), strict=True):
                    for i, value in zip(chunk, results, strict=True):
                        table[i][j] = value
                        if record:
                            store.add(
                                {
                                    "task": _row_id(key, logs_[j], points[i]),
                                    "key": key,
                                    "log": str(logs_[j]),
                                    "values": points[i],
                                    "objective": _json_number(value[objective]),
                                }
                            )
                            evaluated[0] += 1
                return table

            def evaluate(points: list[dict]) -> list[float]:
                table = measure(points, paths, (objective,), True)
                return [_mean([cell[objective] for cell in row]) for row in table]

            records = search(evaluate, space, trials=trials, seed=seed, done=done)
            chosen = best(records)
            search_s = time.perf_counter() - start
            extra = (
                tuple(dict.fromkeys((objective, "ape")))
                if any(s["truth"] for s in survey + held_survey)
                else (objective,)
            )
            start_point = {p.name: p.before for p in space}
            both = _before_after(pool, native, space, chosen["values"], [*paths, *held], extra, inputs)
        tuned_cfg = with_ekf_changes(base_cfg, changes_of(space, chosen["values"], native), where="tune")
        result = _summary(
            objective,
            space,
            records,
            chosen,
            both,
            paths,
            held,
            start_point,
            search_s,
            evaluated[0],
            pool.description,
            notes,
        )
        result["repeat"] = f"ddr-replay run LOG --ekf-config {out / 'tuned_native.yaml'}{inputs.run_flags()}"
        result.update(_write(out, base_cfg, tuned_cfg, survey, result, records, space))
    return result


def _row_id(key: str, log, point: dict) -> str:
    return task_id(key, str(Path(log).resolve()), point)


def _json_number(v: float) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def _mean(values: list) -> float:
    vals = [math.inf if v is None else v for v in values]
    return math.inf if any(not math.isfinite(v) for v in vals) else sum(vals) / len(vals)


def _before_after(pool, native, space, values, logs_, objectives, inputs: LogInputs) -> list[tuple[dict, dict]]:
    """Per log: (the starting configuration's objectives, the tuned one's)."""
    tuned = changes_of(space, values, native)
    tasks = [MeasureTask(str(log), native, ({}, tuned), objectives, inputs) for log in logs_]
    return [tuple(r) for r in pool.map(measure_many, tasks)]


def _summary(objective, space, records, chosen, both, paths, held, start_point, search_s, evaluated, executor, notes):
    n = len(paths)
    train, hold = both[:n], both[n:]

    def per_log(pairs, logs_):
        return [
            {"log": str(p), "before": _clean(b), "after": _clean(a)} for p, (b, a) in zip(logs_, pairs, strict=True)
        ]

    return {
        "objective": objective,
        "before": _mean([b[objective] for b, _a in train]),
        "after": _mean([a[objective] for _b, a in train]),
        "train": per_log(train, paths),
        "holdout": per_log(hold, held),
        "trials": len(records),
        "best_trial": chosen["number"],
        "evaluated": evaluated,
        "executor": executor,
        "elapsed_s": round(search_s, 3),
        # the trials this run evaluated (a resumed one's recorded trials cost nothing): None where none
        "trials_per_minute": round(evaluated / n / search_s * 60, 1) if evaluated and search_s > 0 else None,
        "parameters": {
            p.name: {"before": p.before, "after": chosen["values"][p.name], "low": p.low, "high": p.high} for p in space
        },
        "notes": notes,
    }


def _clean(d: dict) -> dict:
    return {k: (v if v is not None and math.isfinite(v) else None) for k, v in d.items()}


def _write(out: Path, base_cfg, tuned_cfg, survey, result, records, space) -> dict:
    import pandas as pd
    import yaml

    from ddr_replay.scenario.native import to_native
    from ddr_replay.scenario.robot_localization_out import inexpressible, to_robot_localization
    from ddr_replay.viz.tuning import write_convergence_figure

    by_index: dict[int, str] = {}
    kinds: dict[int, str] = {}
    for s in survey:
        for i, topic in s["topics"].items():
            by_index.setdefault(i, topic)
            kinds.setdefault(i, s["resolved"].sensors[i].kind)

    def with_kinds(cfg):  # the kinds the logs' topics gave the "auto" sensors
        return dataclasses.replace(
            cfg, sensors=tuple(dataclasses.replace(s, kind=kinds.get(i, s.kind)) for i, s in enumerate(cfg.sensors))
        )

    ros_tuned, ros_base = with_kinds(tuned_cfg), with_kinds(base_cfg)
    topics = {ros_tuned.sensors[i].name: t for i, t in by_index.items()}
    header = (
        f"robot_localization parameters tuned by ddr-replay tune ({result['objective']}: "
        f"{result['before']:.6g} -> {result['after']:.6g} on the training logs)\nfrom {base_cfg.source}"
    )
    with atomic_path(out / "tuned.yaml") as tmp:
        tmp.write_text(to_robot_localization(ros_tuned, topics, ros_base, header=header))
    missing = inexpressible(ros_tuned, topics)
    native_text = (
        "# Everything ddr-replay tune tuned (covariance scales included):\n# "
        + result["repeat"].replace(str(out / "tuned_native.yaml"), "THIS")
        + "\n"
        + yaml.safe_dump(to_native(tuned_cfg), sort_keys=False, default_flow_style=None, width=120)
    )
    with atomic_path(out / "tuned_native.yaml") as tmp:
        tmp.write_text(native_text)
    frame = pd.DataFrame([{"trial": r["number"], **r["values"], "objective": r["objective"]} for r in records])
    frame["best_so_far"] = frame["objective"].cummin()
    with atomic_path(out / "trials.parquet") as tmp:
        frame.to_parquet(tmp, index=False)
    write_convergence_figure(frame, result["objective"], out / "convergence.png")
    result["driver_changes"] = missing
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text(_report(result))
    return {
        "config": str(out / "tuned_native.yaml"),
        "ros_config": str(out / "tuned.yaml"),
        "files": {name: str(out / name) for name in FILES},
        "driver_changes": missing,
    }


def rate_text(r: dict) -> str:
    if r["trials_per_minute"] is None:
        return "every trial resumed from tasks.jsonl"
    return f"{r['trials_per_minute']} trials/min"


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.6g}"


def _report(r: dict) -> str:
    obj = r["objective"]
    lines = [
        f"# ddr-replay tune: {obj}",
        "",
        f"{r['trials']} trials ({r['executor']}, {r['elapsed_s']:.1f} s, {rate_text(r)}); "
        f"best trial {r['best_trial']}. Mean {obj} over the training logs: {_fmt(r['before'])} -> {_fmt(r['after'])}.",
        "",
        "## Per log",
        "",
        "| set | log | " + " | ".join(f"{k} before | {k} after" for k in _keys(r)) + " |",
        "|---|---|" + "---|---|" * len(_keys(r)),
    ]
    for name, rows in (("train", r["train"]), ("hold-out", r["holdout"])):
        for row in rows:
            cells = " | ".join(f"{_fmt(row['before'].get(k))} | {_fmt(row['after'].get(k))}" for k in _keys(r))
            lines.append(f"| {name} | `{Path(row['log']).name}` | {cells} |")
    lines += ["", "## Parameters", "", "| parameter | before | after | range |", "|---|---|---|---|"]
    for name, p in r["parameters"].items():
        lines.append(f"| `{name}` | {_fmt(p['before'])} | {_fmt(p['after'])} | {p['low']:g} .. {p['high']:g} |")
    lines += [
        "",
        "`tuned.yaml` holds robot_localization's parameters; `tuned_native.yaml` everything tuned; "
        f"`{r['repeat']}` repeats the tuned value.",
    ]
    if r["driver_changes"]:
        lines += [
            "",
            "## What robot_localization cannot express",
            "",
            "Change these in the drivers (or their covariance parameters) to get the tuned behaviour with "
            "`tuned.yaml`:",
            "",
        ] + [f"- {item}" for item in r["driver_changes"]]
    return "\n".join(lines) + "\n"


def _keys(r: dict) -> list[str]:
    keys: list[str] = []
    for row in r["train"] + r["holdout"]:
        keys += [k for k in row["before"] if k not in keys]
    return keys
