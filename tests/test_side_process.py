"""pipeline.side_process: a job run by a second interpreter gives back what it returned, the files it
wrote and its exceptions, as if it had run in this process."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from ddr_replay.errors import OutputError
from ddr_replay.outputs import atomic_path, written_files
from ddr_replay.pipeline.side_process import SideProcess


def write_file(path: Path, text: str) -> dict:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return {"pid": os.getpid(), "modules": "json" in sys.modules}


def fail(path: Path) -> None:
    raise OutputError("disk full", path=path)


def die_unless_here(value: int) -> tuple[int, int]:
    if str(os.getpid()) != os.environ["TEST_PARENT_PID"]:  # the side process ends without an answer
        os._exit(3)
    return value, os.getpid()


def write_then_linger(path: Path, seconds: float) -> None:
    """Writes its output, then takes its time before answering (as a big recording's last flush)."""
    write_file(path, "done")
    time.sleep(seconds)


def test_job_runs_in_another_process_and_its_files_are_tracked_here(tmp_path):
    out = tmp_path / "a.txt"
    side = SideProcess(["json"])
    side.submit(write_file, out, "hello")
    with pytest.raises(RuntimeError), written_files() as tracked:
        value, files, seconds = side.result()
        assert value["pid"] != os.getpid() and value["modules"]  # another interpreter, preloaded
        assert files == [out] and out.read_text() == "hello" and seconds >= 0
        raise RuntimeError("the command fails after its outputs")
    assert tracked == [out] and not out.exists()  # this process's written_files removed it


def test_an_exception_of_the_job_is_raised_here(tmp_path):
    side = SideProcess([])
    side.submit(fail, tmp_path / "x")
    with pytest.raises(OutputError, match="disk full") as err:
        side.result()
    assert err.value.path == tmp_path / "x"


def test_a_side_process_that_dies_leaves_the_job_to_this_process(monkeypatch):
    monkeypatch.setenv("TEST_PARENT_PID", str(os.getpid()))
    side = SideProcess([])
    side.submit(die_unless_here, 7)
    value, files, _s = side.result()
    assert value == (7, os.getpid()) and files == []


def test_cancel_removes_what_the_job_wrote(tmp_path):
    out = tmp_path / "b.txt"
    side = SideProcess([])
    side.submit(write_file, out, "x")
    for _ in range(200):  # the job has written its file (or is about to)
        if out.exists():
            break
        time.sleep(0.05)
    side.cancel()
    assert list(tmp_path.iterdir()) == []


def test_cancel_before_any_job_ends_the_process():
    side = SideProcess(["json"])
    proc = side._proc
    side.cancel()
    assert proc is not None and proc.poll() is not None


def test_run_writes_the_same_outputs_with_and_without_side_processes(tmp_path, monkeypatch):
    from ddr_replay.pipeline import running, side_process

    log = Path(__file__).resolve().parents[1] / "sample_logs" / "create3_fbl_soft.mcap"
    monkeypatch.setattr(side_process, "worth_it", lambda: True)  # whatever cores this process may use
    aside = running.run_one(log, tmp_path / "aside", side_processes=True)
    here = running.run_one(log, tmp_path / "here", side_processes=False)
    assert aside["files"] == here["files"] and {"recording", "trajectory", "velocity_errors"} <= set(aside["files"])
    for name in ("trajectory.png", "velocity_errors.png", "fused.parquet", "control.parquet", "metrics.json"):
        assert (tmp_path / "aside" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name
    assert (tmp_path / "aside" / "replay.rrd").stat().st_size > 0
    assert set(aside["output_s"]) == set(here["output_s"]) == {"tables", "recording", "figures"}


def test_interrupted_while_waiting_for_the_answer_the_job_is_stopped_and_its_file_removed(tmp_path):
    """Ctrl-C or SIGTERM while this process waits for the answer: the side process has written its
    file but not said so. ``cancel`` (what a failed run calls) ends it and removes the file."""
    import signal

    out = tmp_path / "replay.rrd"
    side = SideProcess([])
    side.submit(write_then_linger, out, 30.0, outputs=[out])
    pid = side._proc.pid
    deadline = time.monotonic() + 20
    while not out.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert out.exists()

    def interrupt(_signum, _frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 0.3)
    try:
        with pytest.raises(KeyboardInterrupt):
            side.result()
    finally:
        signal.signal(signal.SIGALRM, previous)
    side.cancel()
    assert not out.exists()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this platform")
def test_no_side_process_for_a_process_pinned_to_one_core():
    import subprocess

    code = (
        "import os; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))});"
        "from ddr_replay.pipeline.side_process import worth_it; print(worth_it())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False"]


CANCEL_EARLY = """
import sys, time
from ddr_replay.pipeline.side_process import SideProcess
for delay in (0, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2):
    side = SideProcess(["matplotlib.figure"])
    time.sleep(delay)
    side.cancel()  # what a run that fails at once (an empty log) does
print("cancelled", file=sys.stderr)
"""


def test_cancelled_while_it_starts_it_ends_without_a_word():
    """A run that failed at once (an empty log) cancelled its side processes while they were still
    importing: SIGINT then printed a KeyboardInterrupt traceback (3 of these 10 starts) under the
    command's one-line error. Cancelled at any point of its start now, it ends silently."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", CANCEL_EARLY], capture_output=True, text=True, cwd=root, timeout=120)
    assert done.returncode == 0 and done.stderr.splitlines() == ["cancelled"], done.stderr
