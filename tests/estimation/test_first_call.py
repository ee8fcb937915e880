"""The fast engine's first call in a fresh process. Three ways to the same machine code: the kernel's
saved image without importing numba at all, numba's cache loaded without its compiler set-up (the
lean load), and numba's own cache load. Same states bit for bit; numba usable afterwards."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "sample_logs" / "create3_fbl_soft.mcap"

# One replay in a fresh interpreter. "image": nothing imports numba first; "lean": numba imported
# (so the image is not used) with the lean cache load; "numba": the lean load undone as well.
SCRIPT = """
import json, sys
import numpy as np
if sys.argv[2] != "image":
    import ddr_replay.estimation._fast_kernel as fk
    if sys.argv[2] == "numba":
        del fk.kernel._cache.load_overload
from ddr_replay.estimation import _kernel_image
from ddr_replay.logs import open_log
from ddr_replay.pipeline.estimating import run_ekf
from ddr_replay.scenario.presets import load_preset
with open_log(sys.argv[1]) as log:
    run = run_ekf(log, load_preset("paper"))
loaded = {m: m in sys.modules for m in ("numba", "numba.np.arraymath", "scipy.linalg")}
image = _kernel_image.load("kernel") is not None
hits = -1 if sys.argv[2] == "image" else sum(fk.kernel._cache_hits.values())
import numba  # compiling something new after either load sets the compiler up as ever
dot = numba.njit(lambda a: np.dot(a, a))(np.ones(3))
r = run.result
again = run_ekf(open_log(sys.argv[1]), load_preset("paper")).result  # again, numba imported by now
print(json.dumps({"loaded": loaded, "image": image, "hits": hits, "dot": dot, "x": r.x.tobytes().hex(),
                  "P": r.final_P.tobytes().hex(), "nis": r.nis.tobytes().hex(),
                  "again": again.final_P.tobytes().hex()}))
"""


def _replay(mode: str, env: dict[str, str] | None = None) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(LOG), mode],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
    )
    return json.loads(done.stdout)


@pytest.mark.skipif(not LOG.exists(), reason="sample log absent")
def test_the_three_loads_give_the_same_states_and_leave_numba_usable():
    _replay("lean")  # compiles and fills numba's cache where it was cold, and saves the image
    image, lean, numba_own = _replay("image"), _replay("lean"), _replay("numba")
    if lean["hits"] == 0:
        pytest.skip("numba's cache is not writable here: every process compiles")
    assert lean["loaded"] == {"numba": True, "numba.np.arraymath": False, "scipy.linalg": False}
    assert numba_own["loaded"] == {"numba": True, "numba.np.arraymath": True, "scipy.linalg": True}
    if image["image"]:  # (no writable folder for the image: the first mode's process ran numba)
        assert image["loaded"] == {"numba": False, "numba.np.arraymath": False, "scipy.linalg": False}
    for key in ("x", "P", "nis"):
        assert image[key] == lean[key] == numba_own[key], key  # bit for bit
    for run in (image, lean, numba_own):
        assert run["dot"] == 3.0
        assert run["again"] == run["P"]
    # a NUMBA_* setting may change what numba compiles: the image is not used, numba runs
    numba_set = _replay("image", {"NUMBA_NUM_THREADS": "1"})
    assert numba_set["loaded"]["numba"] and not numba_set["image"]
    assert numba_set["P"] == image["P"]


def test_signature_tells_apart_what_numba_compiles_apart():
    """The image runs only for arguments of the exact types it was compiled for: numba would compile
    another overload for another dtype, dimension count, layout or writability."""
    import numpy as np

    from ddr_replay.estimation._kernel_image import signature

    a = np.zeros((3, 4))
    base = signature((a, True, 1.0))
    assert signature((np.zeros((5, 4)), True, 2.0)) == base  # shapes and values: the same code
    frozen = np.zeros((3, 4))
    frozen.flags.writeable = False
    for other in (a.astype(np.float32), a[None], np.asfortranarray(a), a[:, ::2], frozen):
        assert signature((other, True, 1.0)) != base
    assert signature((a, 1, 1.0)) != base  # an int is not a bool
    assert signature((a, True, np.float32(1.0))) != base


def test_an_image_is_kept_only_when_the_loader_can_resolve_every_symbol():
    """A symbol the linker cannot resolve would end the process (no exception to fall back on): the
    image is saved only for code whose every declaration the loader gives or the process has."""
    import llvmlite.binding as ll

    from ddr_replay.estimation._kernel_image import _resolvable

    def bitcode(*lines: str) -> bytes:
        return ll.parse_assembly("".join(line + chr(10) for line in lines)).as_bitcode()

    known = (
        "declare ptr @PyTuple_New(i64)",  # Python's C API
        "declare void @numba_gil_ensure(ptr)",  # numba's helpers
        "declare double @llvm.cos.f64(double)",  # an intrinsic (the C library)
    )
    assert _resolvable(bitcode(*known))
    assert not _resolvable(bitcode(*known, "declare void @nrt_compiled_at_run_time()"))
    assert not _resolvable(bitcode('@".numba.unresolved$f" = external global ptr'))
