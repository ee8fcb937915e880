"""The record of a batch's finished tasks: one JSON line per task, appended (and flushed) as each one
completes, so that an interrupted batch resumes where it stopped."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path


def task_id(*parts) -> str:
    """A stable id of a task from what defines it (JSON-encodable parts)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


class TaskStore:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rows: dict[str, dict] = {}
        self._cut = False  # the file ends inside a line: the next row starts on a line of its own
        if self.path.exists():
            text = self.path.read_text(encoding="utf-8")
            self._cut = bool(text) and not text.endswith("\n")
            for line in text.splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # the line being written when the batch was stopped
                if isinstance(row, dict) and "task" in row:
                    self.rows[row["task"]] = row

    def done(self, task: str, *, retry_failed: bool = False) -> bool:
        row = self.rows.get(task)
        return row is not None and not (retry_failed and row.get("error"))

    def add(self, row: dict) -> None:
        self.rows[row["task"]] = row
        with self.path.open("a", encoding="utf-8") as f:
            f.write(("\n" if self._cut else "") + json.dumps(row, default=str) + "\n")
            self._cut = False
            f.flush()
