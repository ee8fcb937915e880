"""Issue 14, output safety: --force replaces only a command's own regular files, never inside an input;
one writer per output folder; the umask's modes; SIGTERM unwinds like Ctrl-C; a failed command leaves
nothing that looks complete. Every command runs as the user runs it, in a subprocess."""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "TERMINAL_WIDTH": "200", "_TYPER_FORCE_DISABLE_TERMINAL": "1"}


def cli(*args, umask: int | None = None, quiet: bool = True) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable,
        "-m",
        "cli.main",
        *(["-q"] if quiet else []),
        *(a if isinstance(a, bytes) else str(a) for a in args),
    ]
    return subprocess.run(
        cmd, capture_output=True, text=True, cwd=ROOT, env=ENV, timeout=120, umask=-1 if umask is None else umask
    )


def start(*args, new_session: bool = False) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "cli.main", "-q", *map(str, args)],
        cwd=ROOT,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=new_session,  # its own process group: its workers are in it
    )


def one_line_error(proc: subprocess.CompletedProcess, *words: str) -> str:
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ddr-replay: error: "), proc.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def wait_for(predicate, what: str, limit_s: float = 60.0) -> None:
    deadline = time.monotonic() + limit_s
    while not predicate():
        assert time.monotonic() < deadline, f"never saw {what}"
        time.sleep(0.02)


def temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith((".tmp", ".lock")))


@pytest.fixture(scope="module")
def sim(tmp_path_factory) -> Path:
    """A 20 s closed-loop log (long enough for `run` to measure)."""
    out = tmp_path_factory.mktemp("logs") / "sim"
    proc = cli("simulate", "-o", out, "--duration", "20")
    assert proc.returncode == 0, proc.stderr
    return out


# --- rule 1: --force replaces the command's own regular files only ---------------------------------


def test_simulate_force_keeps_unrelated_files(tmp_path):
    target = tmp_path / "thesis"
    (target / "sub").mkdir(parents=True)
    (target / "thesis.tex").write_text("chapter 1")
    (target / "sub" / "data.csv").write_text("a,b")
    one_line_error(cli("simulate", "-o", target, "--duration", "5", "--force"), "thesis.tex", "not part of a log")
    assert (target / "thesis.tex").read_text() == "chapter 1" and (target / "sub" / "data.csv").read_text() == "a,b"
    assert temps(tmp_path) == []


def test_simulate_force_replaces_its_own_log(tmp_path):
    out = tmp_path / "a" / "b"  # rule 7: missing parents of a folder output are created
    assert cli("simulate", "-o", out, "--duration", "5").returncode == 0
    one_line_error(cli("simulate", "-o", out, "--duration", "5"), "--force")
    before = (out / "metadata.yaml").stat().st_ino
    assert cli("simulate", "-o", out, "--duration", "5", "--seed", "2", "--force").returncode == 0
    assert (out / "metadata.yaml").stat().st_ino != before and sorted(p.name for p in out.iterdir()) == [
        "b.mcap",
        "metadata.yaml",
    ]
    assert temps(out.parent) == []


def test_export_refuses_to_replace_a_device(sim, tmp_path):
    line = one_line_error(
        cli("export", sim, "--topic", "/odom", "-o", "/dev/full", "--force"), "/dev/full", "character device"
    )
    assert "regular file" in line
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    one_line_error(cli("export", sim, "--topic", "/odom", "-o", fifo, "--force"), "fifo")
    link = tmp_path / "null.csv"
    link.symlink_to("/dev/null")
    one_line_error(cli("export", sim, "--topic", "/odom", "-o", link, "--force"), "character device")
    assert link.is_symlink() and stat.S_ISFIFO(fifo.lstat().st_mode)


def test_control_force_keeps_other_files_and_refuses_folders_in_the_way(sim, tmp_path):
    out = tmp_path / "ctl"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    one_line_error(cli("control", sim, "--state", "wheel_odom", "-o", out), "notes.txt", "--force")
    (out / "summary.json").write_text("{}")  # an earlier run's
    (out / "control.csv").mkdir()  # a folder where the command writes a file: refused, not replaced
    one_line_error(cli("control", sim, "--state", "wheel_odom", "-o", out, "--force"), "control.csv", "folder")
    assert (out / "control.csv").is_dir() and (out / "notes.txt").read_text() == "mine"
    # rule 6: what the failed run wrote (control.parquet), and the summary that would call the folder
    # complete, are gone
    assert sorted(p.name for p in out.iterdir()) == ["control.csv", "notes.txt"]
    (out / "control.csv").rmdir()
    assert cli("control", sim, "--state", "wheel_odom", "-o", out, "--force").returncode == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "summary.json").stat().st_size > 2


# --- rule 2: never into an input --------------------------------------------------------------------


def test_run_and_sweep_refuse_the_input_folder(sim, tmp_path):
    logs = tmp_path / "logsA"
    logs.mkdir()
    os.symlink(sim, logs / "s1")
    before = sorted(p.name for p in logs.iterdir())
    one_line_error(cli("run", logs, "-o", logs, "--force"), str(logs), "input")
    one_line_error(cli("run", sim, "-o", sim / "out", "--force"), "input")
    grid = tmp_path / "g.yaml"
    grid.write_text("grid:\n  controller.eta: [0.0]\n")
    one_line_error(cli("sweep", logs, "--grid", grid, "-o", logs, "--force"), str(logs), "input")
    assert sorted(p.name for p in logs.iterdir()) == before
    assert sorted(p.name for p in sim.iterdir()) == ["metadata.yaml", "sim.mcap"]


# --- rule 3: one writer per output folder -----------------------------------------------------------


def test_a_live_lock_stops_a_second_writer_and_a_stale_one_is_taken_over(sim, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".ddr-replay.lock").write_text(f"{holder.pid} run\n")
        one_line_error(cli("control", sim, "--state", "wheel_odom", "-o", out), str(holder.pid), "being written")
        assert (out / ".ddr-replay.lock").read_text() == f"{holder.pid} run\n"  # not ours to remove
    finally:
        holder.kill()
        holder.wait()
    proc = cli("control", sim, "--state", "wheel_odom", "-o", out, quiet=False)  # its process is gone: stale
    assert proc.returncode == 0, proc.stderr
    assert "stale lock" in proc.stderr and str(holder.pid) in proc.stderr
    assert (out / "summary.json").is_file() and temps(out) == []


def test_two_simulates_into_one_output(tmp_path):
    out = tmp_path / "log"
    first = start("simulate", "-o", out, "--duration", "120")
    try:
        wait_for(lambda: (tmp_path / ".log.ddr-replay.lock").exists(), "the first writer's lock")
        line = one_line_error(cli("simulate", "-o", out, "--duration", "5", "--force"), str(first.pid))
        assert "simulate" in line
    finally:
        first.send_signal(signal.SIGTERM)
        first.wait(60)
    assert first.returncode == 143 and temps(tmp_path) == [] and not out.exists()


# --- rule 4: modes under the umask ------------------------------------------------------------------


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600)])
def test_outputs_respect_the_umask(sim, tmp_path, umask, mode):
    csv = tmp_path / "odom.csv"
    assert cli("export", sim, "--topic", "/odom", "-o", csv, umask=umask).returncode == 0
    assert stat.S_IMODE(csv.stat().st_mode) == mode
    out = tmp_path / "ctl"
    assert cli("control", sim, "--state", "wheel_odom", "-o", out, umask=umask).returncode == 0
    assert {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()} == {
        "control.parquet": mode,
        "control.csv": mode,
        "summary.json": mode,
    }


# --- rule 5: SIGTERM is Ctrl-C; leftovers of SIGKILL do not block --------------------------------------


FORKED_CHILD = """
import os, signal, sys, time
from cli.errors import install_signal_handlers
install_signal_handlers()
pid = os.fork()
if pid == 0:  # a worker before its own handler is set (the pool's initializer)
    time.sleep(30)
    os._exit(0)
time.sleep(0.3)
os.kill(pid, signal.SIGTERM)
_, status = os.waitpid(pid, 0)
print(os.waitstatus_to_exitcode(status))
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_sigterm_in_a_forked_worker_before_its_handler_ends_it_quietly():
    """The command's SIGTERM handler raises in the command only: a process forked from it and signalled
    before the pool's initializer ran exits 143 without a traceback (the CI once printed the at-fork
    machinery's)."""
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", FORKED_CHILD], capture_output=True, text=True, cwd=root, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "143" and "Traceback" not in proc.stderr, proc.stderr


def test_sigterm_mid_run_exits_143_and_leaves_nothing(sim, tmp_path):
    out = tmp_path / "run"
    proc = start("run", sim, "-o", out, "--no-recording", "--no-figures")
    wait_for(lambda: out.is_dir() and any(p.name.endswith(".tmp") for p in out.iterdir()), "a temporary file")
    proc.send_signal(signal.SIGTERM)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr and "terminated" in stderr
    assert not out.exists()  # no temporary, no lock, no half of the outputs, not the folder it made


def test_leftovers_of_a_killed_run_do_not_block_a_rerun(sim, tmp_path):
    out = tmp_path / "ctl"
    out.mkdir()
    (out / ".control.parquet.k1ll3d00.tmp").write_bytes(b"PAR1 half")
    (tmp_path / ".sim.ab12cd34.tmp").mkdir()
    (tmp_path / ".odom.csv.zz99yy88.tmp").write_text("half")
    assert cli("control", sim, "--state", "wheel_odom", "-o", out).returncode == 0  # no --force needed
    assert temps(out) == [] and (out / "control.parquet").is_file()
    assert cli("simulate", "-o", tmp_path / "sim", "--duration", "5").returncode == 0
    assert cli("export", sim, "--topic", "/odom", "-o", tmp_path / "odom.csv").returncode == 0
    assert temps(tmp_path) == []


# --- rule 6: a failed command leaves nothing that looks complete -------------------------------------


def test_failed_run_removes_what_it_wrote_and_the_old_report(sim, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("report.md", "config.json", "metrics.json", "velocity_errors.png", "extra.txt"):
        (out / name).write_text("an earlier run's" if name != "extra.txt" else "mine")
    (out / "trajectory.png").mkdir()  # the figures stage fails, after the tables were written
    one_line_error(cli("run", sim, "-o", out, "--no-recording", "--force"), "trajectory.png")
    # the tables it wrote and the report that would call the folder complete are gone; what it did not
    # get to (the earlier run's config.json, metrics.json, second figure) and the user's file stay
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json",
        "extra.txt",
        "metrics.json",
        "trajectory.png",
        "velocity_errors.png",
    ]


# --- rule 7: outputs that cannot be written ----------------------------------------------------------


def test_unwritable_outputs_are_one_line_errors(sim, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    one_line_error(cli("simulate", "-o", blocker / "log", "--duration", "5"), "file.txt")
    one_line_error(cli("run", sim, "-o", blocker), "not a folder")
    one_line_error(cli("ekf", sim, "--preset", "paper", "-o", blocker / "sub" / "out"), "file.txt")
    one_line_error(cli("export", sim, "--topic", "/odom", "-o", blocker / "x.csv"), "not a folder")
    one_line_error(cli("export", sim, "--topic", "/odom", "-o", tmp_path / "missing" / "x.csv"), "does not exist")
    one_line_error(cli("export", sim, "--topic", "/odom", "-o", os.fsencode(tmp_path) + b"/bad\xff.csv"), "UTF-8")
    one_line_error(cli("simulate", "-o", os.fsencode(tmp_path) + b"/bad\xff", "--duration", "5"), "UTF-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


# --- rule 8: another grid into a sweep folder ---------------------------------------------------------


def test_another_grid_needs_force(sim, tmp_path):
    g1, g2 = tmp_path / "g1.yaml", tmp_path / "g2.yaml"
    g1.write_text("grid:\n  controller.eta: [0.0]\n")
    g2.write_text("grid:\n  controller.eta: [0.8]\n")
    out = tmp_path / "sweep"
    assert cli("sweep", sim, "--grid", g1, "-o", out, "--workers", "1").returncode == 0
    results = (out / "results.parquet").read_bytes()
    assert cli("sweep", sim, "--grid", g1, "-o", out, "--workers", "1").returncode == 0  # the same grid resumes
    one_line_error(cli("sweep", sim, "--grid", g2, "-o", out, "--workers", "1"), "another sweep", "--force")
    assert (out / "results.parquet").read_bytes() == results
    assert cli("sweep", sim, "--grid", g2, "-o", out, "--workers", "1", "--force").returncode == 0
    assert (out / "results.parquet").read_bytes() != results and temps(out) == []


# --- issue 14, second campaign --------------------------------------------------------------------


def test_a_lock_whose_pid_was_reused_is_stale(sim, tmp_path):
    """A lock names its process by pid and start time (field 22 of /proc/PID/stat): a live pid that
    started at another time is not the writer, so its lock is stale."""
    if not Path(f"/proc/{os.getpid()}/stat").exists():
        pytest.skip("no /proc: a lock can only name its pid here")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".ddr-replay.lock").write_text(f"{os.getpid()} run\nstart 1\n")  # this pytest's pid: alive
    proc = cli("control", sim, "--state", "wheel_odom", "-o", out, quiet=False)
    assert proc.returncode == 0, proc.stderr
    assert f"stale lock {out / '.ddr-replay.lock'} of process {os.getpid()}, whose number now belongs" in proc.stderr
    assert (out / "summary.json").is_file() and temps(out) == []
    # the true start time: the writer is alive, the second one refused
    with open(f"/proc/{os.getpid()}/stat") as f:
        start = f.read().rsplit(")", 1)[1].split()[19]
    (out / ".ddr-replay.lock").write_text(f"{os.getpid()} run\nstart {start}\n")
    one_line_error(cli("control", sim, "--state", "wheel_odom", "-o", out, "--force"), str(os.getpid()), "(run)")


@pytest.fixture
def tmpfs(tmp_path):
    """mount(size, ro) -> a fresh tmpfs folder, unmounted at the end; skips where mounting is denied."""
    mounted: list[Path] = []

    def mount(options: str) -> Path:
        where = tmp_path / f"fs{len(mounted)}"
        where.mkdir()
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)], capture_output=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.decode(errors='replace').strip()})")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", str(where)], check=False)


def _fill(folder: Path) -> None:
    with contextlib.suppress(OSError), open(folder / "filler", "wb") as f:
        while True:
            f.write(b"x" * 4096)
            f.flush()


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["export", "{sim}", "--topic", "/odom", "-o", "{fs}/odom.csv"], "odom.csv"),
        (["control", "{sim}", "--state", "wheel_odom", "-o", "{fs}/ctl"], "ctl"),
        (["simulate", "-o", "{fs}/a/log", "--duration", "5"], "a"),
        (["run", "{sim}", "-o", "{fs}/run", "--no-recording", "--no-figures"], "run"),
    ],
)
@pytest.mark.parametrize("kind", ["read-only", "full"])
def test_a_read_only_or_full_filesystem_is_one_line_and_leaves_nothing(sim, tmpfs, args, name, kind):
    fs = tmpfs("size=1m,ro" if kind == "read-only" else "size=64k")
    if kind == "full":
        _fill(fs)
    proc = cli(*[a.format(sim=sim, fs=fs) for a in args])
    line = one_line_error(proc, str(fs))
    assert ("Read-only file system" if kind == "read-only" else "No space left on device") in line
    assert sorted(p.name for p in fs.iterdir()) == ([] if kind == "read-only" else ["filler"]), name


def test_dev_full_as_an_output_is_refused_and_stays_a_device(sim):
    one_line_error(cli("export", sim, "--topic", "/odom", "-o", "/dev/full"), "/dev/full", "character device")
    one_line_error(cli("ape", sim, "/ground_truth", "/odom", "--plot", "/dev/full", "--force"), "/dev/full")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def _group(pgid: int) -> list[int]:
    """The processes left in process group ``pgid`` (from /proc)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError, IndexError, ValueError):
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                if int(fields[2]) == pgid and fields[0] != "Z":
                    pids.append(int(entry.name))
    return pids


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_sigterm_with_two_workers_exits_143_and_leaves_no_temps_and_no_children(sim, tmp_path, command):
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc to list the process group")
    out = tmp_path / "out"
    if command == "sweep":
        grid = tmp_path / "g.yaml"
        # enough tasks that the signal finds them running (it is sent once both workers exist)
        etas = ", ".join(f"{0.05 * k:.2f}" for k in range(40))
        grid.write_text(f"grid:\n  controller.eta: [{etas}]\n")
        args = ["sweep", sim, sim, "--grid", grid, "-o", out, "--workers", "2"]
    else:
        args = ["tune", sim, "-o", out, "--trials", "400", "--workers", "2"]
    proc = start(*args, new_session=True)
    try:
        wait_for(lambda: len(_group(proc.pid)) >= 3, "the two workers")  # the command and its workers
        proc.send_signal(signal.SIGTERM)
        _stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr and "terminated" in stderr, stderr
    wait_for(lambda: _group(proc.pid) == [], "the workers to end", limit_s=10)
    assert [p for p in out.rglob("*") if p.name.endswith((".tmp", ".lock"))] == []


def test_nested_output_blocks_that_record_the_same_file(tmp_path):
    """A block inside another records each file in both (run's per-log block inside the folder's);
    ending the inner one took the outer's list off (equal lists: list.remove), so a file written after
    it went untracked and the outer block's end raised ValueError. The outer failure removes both."""
    from ddr_replay.outputs import atomic_path, written_files

    first, second = tmp_path / "first.txt", tmp_path / "second.txt"
    with pytest.raises(RuntimeError, match="later"), written_files() as outer:
        with written_files() as inner, atomic_path(first) as tmp:
            tmp.write_text("x")
        assert inner == outer == [first]
        with atomic_path(second) as tmp:
            tmp.write_text("y")
        assert outer == [first, second]
        raise RuntimeError("later")
    assert not first.exists() and not second.exists()
