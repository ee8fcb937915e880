"""The fast engine's first call in a fresh process: the cached kernel loads without numba's compiler
set-up, and runs the same machine code as numba's own cache load."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "sample_logs" / "create3_fbl_soft.mcap"

# One replay in a fresh interpreter; "numba" undoes the lean load, so numba's own cache load runs.
SCRIPT = """
import json, sys
import numpy as np
import ddr_replay.estimation._fast_kernel as fk
if sys.argv[2] == "numba":
    del fk.kernel._cache.load_overload
from ddr_replay.logs import open_log
from ddr_replay.pipeline.estimating import run_ekf
from ddr_replay.scenario.presets import load_preset
with open_log(sys.argv[1]) as log:
    run = run_ekf(log, load_preset("paper"))
loaded = {m: m in sys.modules for m in ("numba.np.arraymath", "scipy.linalg")}
hits = sum(fk.kernel._cache_hits.values())
import numba  # compiling something new after the lean load sets the compiler up as ever
dot = numba.njit(lambda a: np.dot(a, a))(np.ones(3))
r = run.result
print(json.dumps({"loaded": loaded, "hits": hits, "dot": dot, "x": r.x.tobytes().hex(),
                  "P": r.final_P.tobytes().hex(), "nis": r.nis.tobytes().hex()}))
"""


def _replay(mode: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(LOG), mode], capture_output=True, text=True, check=True, cwd=ROOT
    )
    return json.loads(done.stdout)


@pytest.mark.skipif(not LOG.exists(), reason="sample log absent")
def test_cached_kernel_loads_without_the_compiler_and_gives_the_same_states():
    _replay("lean")  # compiles and fills numba's cache where it was cold
    lean, numba_own = _replay("lean"), _replay("numba")
    if lean["hits"] == 0:
        pytest.skip("numba's cache is not writable here: every process compiles")
    assert lean["loaded"] == {"numba.np.arraymath": False, "scipy.linalg": False}
    assert numba_own["loaded"] == {"numba.np.arraymath": True, "scipy.linalg": True}  # what the lean load avoids
    for key in ("x", "P", "nis"):
        assert lean[key] == numba_own[key], key  # bit for bit
    assert lean["dot"] == numba_own["dot"] == 3.0
