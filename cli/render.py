"""Human-readable output of the commands (rich tables on stdout)."""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from ddr_replay.pipeline import describe_drops

if TYPE_CHECKING:
    from rich.console import JustifyMethod


def _console():
    from rich.console import Console

    return Console(file=sys.stdout, width=None if sys.stdout.isatty() else 160, highlight=False)


def _time(ns: int | None) -> str:
    if ns is None:
        return "-"
    if ns > 10**17:  # epoch nanoseconds: show the date
        return datetime.fromtimestamp(ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"
    return f"{ns / 1e9:.3f} s"


def info_table(result: dict) -> None:
    from rich.table import Table

    console = _console()
    console.print(f"[bold]{result['path']}[/bold]  {result['format']} ({result['storage']})")
    console.print(
        f"  {result['message_count']} messages, {result['duration_s']:.3f} s, "
        f"{_time(result['start_ns'])} .. {_time(result['end_ns'])}"
    )
    table = Table(show_edge=False, pad_edge=False)
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("topic", "left"),
        ("type", "left"),
        ("count", "right"),
        ("rate Hz", "right"),
        ("decodes", "left"),
        ("problem", "left"),
    )
    for col, justify in columns:
        table.add_column(col, justify=justify, overflow="fold")
    for t in result["topics"]:
        rate = "-" if t["rate_hz"] is None else f"{t['rate_hz']:.2f}"
        table.add_row(
            t["name"], t["type"], str(t["count"]), rate, "yes" if t["decodable"] else "NO", t["problem"] or ""
        )
    console.print(table)
    if result["roles"]:
        roles = ", ".join(f"{role}={topic}" for role, topic in result["roles"].items())
        console.print(f"  roles: {roles}")
    else:
        console.print("  roles: none detected (set them with --role ROLE=TOPIC)")
    for note in result.get("salvage", []):
        console.print(f"  salvage: {note}")
    if "scenario" in result:
        sc = result["scenario"]
        summary = ", ".join(f"{k}={v}" for k, v in sc.items() if not isinstance(v, dict | list))
        console.print(f"  scenario: {summary}")
    for problem in result["problems"]:
        console.print(f"  problem: {problem}")
    console.print()


def ekf_summary(summary: dict) -> None:
    from rich.table import Table

    console = _console()
    f = summary["final"]
    console.print(f"[bold]{summary['log']}[/bold]  EKF ({summary['engine']} engine), {summary['config']}")
    console.print(
        f"  {summary['measurements']} measurements fused in {summary['elapsed_s']:.3f} s; final at "
        f"{_since_start(f)} (stamp {_time(f['t_ns'])}): "
        f"x {f['x']:.4f}  y {f['y']:.4f}  z {f['z']:.4f}  yaw {f['yaw']:.4f}  vx {f['vx']:.4f}  vyaw {f['vyaw']:.4f}"
    )
    table = Table(show_edge=False, pad_edge=False)
    for col in ("input", "topic", "part", "used", "rejected", "dropped", "innovation RMS", "NIS mean"):
        table.add_column(col, overflow="fold")
    for name, s in summary["sensors"].items():
        dropped = describe_drops(s)
        for part, p in s["parts"].items():
            rms = ", ".join(f"{k} {v:.3g}" for k, v in p["innovation_rms"].items())
            nis = "-" if p["nis_mean"] is None else f"{p['nis_mean']:.2f} (dof {p['nis_dof_mean']:.1f})"
            table.add_row(name, s["topic"] or "", part, str(p["used"]), str(p["rejected"]), dropped, rms, nis)
            dropped = ""  # once per input
        if not s["parts"]:
            table.add_row(name, s["topic"] or "", "-", "0", "0", dropped, "", "-")
    console.print(table)
    _notes_and_outputs(console, summary)


def _since_start(final: dict) -> str:
    t = final.get("t_from_start_s")
    return "-" if t is None else f"{t:.3f} s from the log start"


def _notes_and_outputs(console, summary: dict) -> None:
    for note in summary["notes"]:
        console.print(f"  note: {note}")
    for name, path in summary.get("outputs", {}).items():
        console.print(f"  {name}: {path}")
    console.print()


def _num(v, fmt=".4f") -> str:
    """``v`` formatted, or "-" when there is none (None, or NaN: not computable, e.g. from one tick)."""
    return "-" if v is None or v != v else format(v, fmt)


def control_summary(summary: dict) -> None:
    from rich.table import Table

    console = _console()
    p = summary["parameters"]
    e = summary["cmd_error"]
    console.print(
        f"[bold]{summary['log']}[/bold]  controller {p['preset']} (eta {p['eta_v']:g}/{p['eta_omega']:g}, "
        f"{p['conversion']} conversion), state {summary['state']}"
    )
    console.print(f"  {summary['ticks']} ticks at {summary['tick_rule']}")
    console.print(
        f"  command vs logged: v RMSE {_num(e['v_rmse'])} (max {_num(e['v_max'])}) m/s, "
        f"omega RMSE {_num(e['omega_rmse'])} (max {_num(e['omega_max'])}) rad/s, lag {_num(e['lag_s'], '.3f')} s"
    )
    console.print(f"  one-step predicted tracking error: {_num(summary['one_step_tracking_error_m'])} m")
    if "sweep" in summary:
        table = Table(show_edge=False, pad_edge=False)
        for col in ("eta", "v RMSE", "omega RMSE", "lag s", "one-step tracking m", "v~ RMS v", "v~ RMS omega"):
            table.add_column(col, justify="right")
        for row in summary["sweep"]:
            c = row["cmd_error"]
            table.add_row(
                f"{row['eta']:g}",
                _num(c["v_rmse"]),
                _num(c["omega_rmse"]),
                _num(c["lag_s"], ".3f"),
                f"{row['one_step_tracking_error_m']:.4f}",
                f"{row['v_tilde_rms'][0]:.4f}",
                f"{row['v_tilde_rms'][1]:.4f}",
            )
        console.print(table)
    _notes_and_outputs(console, summary)


def metrics_summary(result: dict) -> None:
    from rich.table import Table

    console = _console()
    head = f"[bold]{result['log']}[/bold]  state {result['state']}"
    if "controller" in result:
        head += f"; controller {result['controller']['preset']} (eta {result['controller']['eta_v']:g})"
    console.print(head)
    if "window" in result:
        w = result["window"]
        console.print(
            f"  steady-state window {w['start_s']:.2f} .. {w['end_s']:.2f} s after the controller start ({w['rule']})"
        )
        table = Table(show_edge=False, pad_edge=False)
        for col in ("error", "RMSE", "mean", "max", "std"):
            table.add_column(col, justify="right" if col != "error" else "left")
        for name in ("E_x", "E_y", "E_theta", "E_v", "E_omega", "along_track", "cross_track", "heading"):
            st = result["stats"][name]
            table.add_row(name, f"{st['rmse']:.4f}", f"{st['mean']:+.4f}", f"{st['max']:.4f}", f"{st['std']:.4f}")
        console.print(table)
        console.print(f"  E_v, E_omega: {result['velocity_error']}")
    est = result.get("estimation")
    if est:
        t2 = Table(
            show_edge=False, pad_edge=False, title=f"against {est['ground_truth']} (alignment {est['alignment']})"
        )
        for col in (
            "source",
            "topic",
            "pairs",
            "dropped",
            "dimension",
            "APE RMSE m",
            "yaw RMSE rad",
            "v RMSE m/s",
            "omega RMSE rad/s",
        ):
            t2.add_column(col)
        for name, src in est["sources"].items():
            dropped = (src.get("association") or {}).get("dropped_in_gaps", 0)
            t2.add_row(
                name,
                src["topic"],
                str(src["associated"]),
                str(dropped),
                src.get("dimension", ""),
                f"{src['ape_translation_rmse']:.4f}",
                f"{src['yaw']['rmse']:.4f}",
                f"{src['v']['rmse']:.4f}" if "v" in src else "-",
                f"{src['omega']['rmse']:.4f}" if "omega" in src else "-",
            )
        console.print(t2)
    for note in result.get("notes", []):
        console.print(f"  note: {note}")
    for item in result.get("skipped", []):
        console.print(f"  skipped: {item}")
    console.print()
