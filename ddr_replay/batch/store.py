"""The record of a batch's finished tasks: one JSON line per task, appended (and flushed) as each one
completes, so that an interrupted batch resumes where it stopped."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path


def task_id(*parts) -> str:
    """A stable id of a task from what defines it (JSON-encodable parts)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def log_identity(path: str | Path) -> list:
    """What tells one recording from another at the same path: its resolved path and each file's
    name, size and modification time (a log replaced in place resumes nothing of the old one's)."""
    p = Path(path).resolve()
    files = sorted(f for f in p.iterdir() if f.is_file()) if p.is_dir() else [p]
    out: list = [str(p)]
    for f in files:
        try:
            st = f.stat()
        except OSError:
            continue
        out.append([f.name, st.st_size, st.st_mtime_ns])
    return out


class TaskStore:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rows: dict[str, dict] = {}
        self._cut = False  # the file ends inside a line: the next row starts on a line of its own
        self.garbled = 0  # lines that are no task's row (their tasks run again)
        if self.path.exists():
            from ddr_replay.errors import ConfigError
            from ddr_replay.jsonio import loads

            try:
                text = self.path.read_bytes().decode("utf-8", errors="replace")
            except OSError as err:
                raise ConfigError(f"cannot read ({err.strerror or err})", path=self.path) from None
            self._cut = bool(text) and not text.endswith("\n")
            for line in text.splitlines():
                if not line.strip():
                    continue
                try:
                    row = loads(line, "tasks.jsonl line")
                except ConfigError:
                    row = None  # e.g. the line being written when the batch was stopped
                if isinstance(row, dict) and isinstance(row.get("task"), str):
                    self.rows[row["task"]] = row
                else:
                    self.garbled += 1

    def done(self, task: str, *, retry_failed: bool = False) -> bool:
        row = self.rows.get(task)
        return row is not None and not (retry_failed and row.get("error"))

    def add(self, row: dict) -> None:
        from ddr_replay.jsonio import dumps

        self.rows[row["task"]] = row
        with self.path.open("a", encoding="utf-8") as f:
            f.write(("\n" if self._cut else "") + dumps(row, default=str) + "\n")
            self._cut = False
            f.flush()
