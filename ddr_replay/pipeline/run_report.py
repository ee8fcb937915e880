"""report.md of one run: what was replayed, how, what came out, what was skipped, where the files are."""

from __future__ import annotations

from pathlib import Path

FILE_WHAT = {
    "recording": "the Rerun recording (open it with `ddr-replay view` or `rerun`)",
    "trajectory": "the trajectory against the reference (figure)",
    "velocity_errors": "the velocity errors over time (figure)",
    "fused": "the EKF state after every fused measurement",
    "control": "the re-simulated controller, tick by tick",
    "config": "the resolved configuration (give it to --config to repeat the run)",
    "metrics": "the metrics, as JSON",
}


def _fmt(v, digits: int = 4) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def report(s: dict) -> str:
    """report.md: what was replayed, how, what came out, what was skipped, where the files are."""
    from ddr_replay.estimation.replay import describe_drops

    lines = [f"# ddr-replay run: {Path(s['log']['path']).name}", ""]
    i = s["log"]
    lines += [
        f"- log: `{i['path']}` ({i['format']}, {i['storage']}), {i['duration_s']:.1f} s, {i['messages']} messages, "
        + ("read once in windows (bounded memory)" if i.get("windowed") else "read whole"),
        "- roles: " + (", ".join(f"{k} `{v}`" for k, v in i["roles"].items()) or "none detected"),
    ]
    lines += [f"- SALVAGED (read with --salvage): {note}" for note in i.get("salvage") or []]
    lines += [f"- {i['scan_odom']['note']}"] if i.get("scan_odom") else []
    if s["scenario"]:
        sc = s["scenario"]
        lines.append(
            f"- scenario: {sc.get('preset')} robot, {sc.get('controller')} controller (eta {sc.get('eta')}), "
            f"{sc.get('floor')} floor, seed {sc.get('seed')}"
        )
    lines.append("")
    if s["ekf"]:
        e = s["ekf"]
        f = e["final"]
        lines += [
            "## State estimation (EKF replay)",
            "",
            f"{e['config']}, {e['engine']} engine, {e['measurements']} measurements; final state x {f['x']:.4f} m, "
            f"y {f['y']:.4f} m, yaw {f['yaw']:.4f} rad, vx {f['vx']:.4f} m/s, vyaw {f['vyaw']:.4f} rad/s.",
            "",
            "| input | topic | used | rejected | dropped before the filter |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {name} | `{st['topic']}` | {st['used']} | {st['rejected']} | {describe_drops(st)} |"
            for name, st in e["sensors"].items()
        ]
        lines += [""] + [f"- note: {n}" for n in e["notes"]] + ([""] if e["notes"] else [])
    lines += _sync_section(s)
    m = s["metrics"]
    if s["control"]:
        c = s["control"]
        err = c["cmd_error"]
        lines += [
            "## Controller re-simulation",
            "",
            f"{c['controller']['preset']} preset, eta {c['controller']['eta_v']:g}, {c['controller']['conversion']} "
            f"conversion, {c['ticks']} ticks at {c['tick_rule']}, on the {c['state']} state.",
            "",
            f"Command reconstruction against the logged commands: v RMSE {_fmt(err['v_rmse'], 6)} m/s (max "
            f"{_fmt(err['v_max'], 6)}), omega RMSE {_fmt(err['omega_rmse'], 6)} rad/s (max "
            f"{_fmt(err['omega_max'], 6)}), "
            f"lag {_fmt(err['lag_s'], 3)} s.",
            "",
        ]
        if m.get("reference_fit"):
            f = m["reference_fit"]
            lines += [
                f"Reference: a circle fitted to the {f['source']}: centre ({f['cx']:.3f}, {f['cy']:.3f}) m, r "
                f"{f['r']:.3f} m, omega {f['omega']:.4f} rad/s; RMS radial residual {f['rms_residual_m']:.4f} m "
                f"({f['rms_residual_rel']:.1%} of r), {f['revolutions']:.2f} revolutions swept.",
                "",
            ]
    if s["control"] and "window" in m:
        w = m["window"]
        lines += [
            "## Tracking metrics (Table I rows)",
            "",
            f"Steady-state window {w['start_s']:.2f} .. {w['end_s']:.2f} s after the controller start ({w['rule']}); "
            f"E_v, E_omega: {m['velocity_error']}.",
            "",
            "| error | RMSE | mean | max | std |",
            "|---|---|---|---|---|",
        ]
        for name in ("E_x", "E_y", "E_theta", "E_v", "E_omega", "along_track", "cross_track", "heading"):
            st = m["stats"][name]
            lines.append(f"| {name} | {st['rmse']:.4f} | {st['mean']:+.4f} | {st['max']:.4f} | {st['std']:.4f} |")
        lines.append("")
    if "estimation" in m:
        est = m["estimation"]
        lines += [
            f"## Estimation errors against `{est['ground_truth']}`",
            "",
            f"Association {est['association']}, alignment {est['alignment']}. APE translation RMSE over the "
            "positions in 3-D (evo's definition; `ddr-replay ape` gives evo's pairs too); the dimension column "
            "says whether the data were planar or projected. Estimates inside a ground-truth gap longer than "
            "the gap limit are not compared (dropped column).",
            "",
            "| source | topic | pairs | dropped | dimension | APE RMSE (m) | yaw RMSE (rad) | v RMSE (m/s) | "
            "omega RMSE (rad/s) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, src in est["sources"].items():
            dropped = (src.get("association") or {}).get("dropped_in_gaps", 0)
            lines.append(
                f"| {name} | `{src['topic']}` | {src['associated']} | {dropped} | {src.get('dimension', '')} | "
                f"{_fmt(src['ape_translation_rmse'])} | {_fmt(src['yaw']['rmse'])} | "
                f"{_fmt(src.get('v', {}).get('rmse'))} | {_fmt(src.get('omega', {}).get('rmse'))} |"
            )
        lines.append("")
    if s["skipped"]:
        lines += ["## Skipped", ""] + [f"- {x}" for x in s["skipped"]] + [""]
    lines += (
        ["## Files", ""]
        + [f"- `{name}`: {FILE_WHAT.get(what, what)}" for what, name in s["files"].items()]
        + [
            "",
            f"Repeat this run exactly: `ddr-replay run {i['path']} --config {Path(s['out_dir']) / 'config.json'} -o DIR"
            + (" --salvage" if i.get("salvage") else "")
            + "`",
            "",
            "Stage times (s): "
            + ", ".join(f"{k} {v:.3f}" for k, v in s["stage_s"].items())
            + " (outputs side by side: "
            + ", ".join(f"{k} {v:.3f}" for k, v in s["output_s"].items())
            + ")",
            "",
        ]
    )
    return "\n".join(lines)


def _sync_section(s: dict) -> list[str]:
    """report.md: the offsets `run --sync` estimated, and the offsets applied."""
    from ddr_replay.pipeline.syncing import SIGNIFICANT

    lines = []
    sync = s.get("sync")
    if sync:
        injected = (s.get("scenario") or {}).get("delays")  # a simulated log records the delays it injected
        lines += [
            "## Sensor time offsets (`ddr-replay sync`)",
            "",
            f"Against `{sync['reference']}` by yaw-rate cross-correlation; > 0: the topic's stamps are late. "
            f"Applied (moved by -offset): the observable ones at least {SIGNIFICANT:g} standard errors from zero, "
            "except the ground truth's."
            + (
                " The last column: the delays the simulator injected (the log's scenario), the truth."
                if injected
                else ""
            ),
            "",
        ]
        lines += [
            "| topic | method | offset (ms) | std (ms) | correlation | latency median / p95 (ms) | applied | note |"
            + (" injected (ms) |" if injected else ""),
            "|---|---|---|---|---|---|---|---|" + ("---|" if injected else ""),
        ]
        for r in sync["topics"]:
            lat = r["latency_s"]
            latency = "-" if lat["median"] is None else f"{lat['median'] * 1000:.1f} / {lat['p95'] * 1000:.1f}"
            ms = lambda v: "-" if v is None else f"{v * 1000:+.2f}"  # noqa: E731
            applied = "reference" if r.get("reference") else ("yes" if r.get("applied") else "no")
            note = r["clock"] if r["observable"] else f"not observable: {r['reason']}"
            corr = "-" if r["correlation"] is None else f"{r['correlation']:.3f}"
            std = "-" if r["std_s"] is None else f"{r['std_s'] * 1000:.2f}"
            lines.append(
                f"| `{r['topic']}` | {r['method']} | {ms(r['offset_s']) if r['observable'] else '-'} | "
                f"{std} | {corr} | {latency} | {applied} | {note} |"
                + (f" {ms(injected.get(r['topic'], 0.0))} |" if injected else "")
            )
        lines.append("")
    if s.get("time_offsets"):
        lines += [
            "Time offsets applied: " + ", ".join(f"`{k}` {v * 1000:+.2f} ms" for k, v in s["time_offsets"].items()),
            "",
        ]
    ape = (sync or {}).get("fused_ape")
    if ape:
        w, wo = ape["with_sync"], ape["without_sync"]
        lines += [
            f"Fused APE against the ground truth: {_fmt(w)} m with sync's offsets, {_fmt(wo)} m without them "
            f"({(w / wo - 1) if wo else float('nan'):+.1%}; measured alike).",
            "",
        ]
    return lines
