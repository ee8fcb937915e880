"""The console script ends without the interpreter's teardown (``cli.main._exit``): what it printed
is all there, atexit handlers ran, and the exit status is the command's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "sample_logs" / "create3_fbl_soft.mcap"

SCRIPT = """
import atexit, sys
atexit.register(lambda: print("atexit ran", file=sys.stderr))
sys.argv = ["ddr-replay", *sys.argv[1:]]
from cli.main import main
main()
print("not reached")
"""


def _run(*args: str, stdout=subprocess.PIPE) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", SCRIPT, *args], stdout=stdout, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )


def test_output_to_a_file_is_flushed_and_atexit_runs(tmp_path):
    out = tmp_path / "summary.json"
    with out.open("w") as f:  # a file: fully buffered, so only a flush puts the JSON there
        done = _run("-q", "ekf", str(LOG), "--preset", "paper", "--json", stdout=f)
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["measurements"] > 0
    assert "not reached" not in out.read_text()
    assert done.stderr.strip().splitlines()[-1] == "atexit ran"


def test_a_bad_input_keeps_its_status_and_message(tmp_path):
    done = _run("ekf", str(tmp_path / "missing.bag"), "--preset", "paper")
    assert done.returncode == 2
    assert "missing.bag" in done.stderr and "atexit ran" in done.stderr
    assert _run("--version").returncode == 0
    assert _run("ekf", "--no-such-flag").returncode == 2


WARNS = """
import sys, warnings
import cli.errors
real = cli.errors.run_app
def run_app(*args, **kwargs):  # a library warning while the command runs
    warnings.warn("No artists with labels\\n  found", UserWarning)
    return real(*args, **kwargs)
cli.errors.run_app = run_app
sys.argv = ["ddr-replay", "--version"]
from cli.main import main
main()
"""


def test_a_library_warning_is_one_line():
    """A warning inside a command prints as one line in the command's own form, not with the source
    file's path and line that Python shows."""
    done = subprocess.run([sys.executable, "-c", WARNS], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        "ddr-replay: warning: No artists with labels found (UserWarning, <string>:6)"
    ], done.stderr
