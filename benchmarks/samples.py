"""The sample set's simulation configurations (sample_logs/generate.py, which is a script, not a
package), for benchmarks that simulate more runs of the same scenarios."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def sample_config(name: str):
    """The SimulationConfig sample_logs/generate.py writes the sample log ``name`` with."""
    spec = importlib.util.spec_from_file_location("sample_generate", ROOT / "sample_logs" / "generate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.LOGS[name][0]
