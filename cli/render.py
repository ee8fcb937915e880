"""Human-readable output of the commands (rich tables on stdout)."""

from __future__ import annotations

import sys
from datetime import UTC, datetime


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
    for col, justify in (("topic", "left"), ("type", "left"), ("count", "right"), ("rate Hz", "right"),
                         ("decodes", "left"), ("problem", "left")):
        table.add_column(col, justify=justify, overflow="fold")
    for t in result["topics"]:
        rate = "-" if t["rate_hz"] is None else f"{t['rate_hz']:.2f}"
        table.add_row(t["name"], t["type"], str(t["count"]), rate, "yes" if t["decodable"] else "NO", t["problem"] or "")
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
