"""One output written by a second process while this one works (the machine's second core).

A command starts the side process as it begins; the side process imports what the output needs
(matplotlib, rerun: about half a second each) while the command reads and fuses, then runs the one
job it is given (a function and its arguments, pickled through a pipe) and sends back what it returned,
the files it wrote and its seconds. A fresh interpreter (not a fork): nothing of this process's threads
or libraries' state is inherited.

Where the side process cannot start, or ends without an answer (killed, crashed), the job runs here,
in this process, as it would have without one; an exception the job raised there is raised here.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

_ROOT = str(Path(__file__).resolve().parents[2])  # the folder holding the ddr_replay package
# The side process's start. ``cancel`` stops it with SIGTERM: until the line below sets the handler
# (the interpreter's own start) SIGTERM ends it silently, before any job could have written anything;
# after, it unwinds as a Ctrl-C does (the job's temporary files go) and ends with 130, without the
# KeyboardInterrupt traceback that a SIGINT landing in its imports printed under the command's output.
# It runs in a session of its own, so that a Ctrl-C at the terminal reaches the command only (which
# cancels it).
_BOOT = (
    "import os, signal\n"
    "def _stop(*_):\n"
    "    raise KeyboardInterrupt\n"
    "signal.signal(signal.SIGTERM, _stop)\n"
    "try:\n"
    "    import runpy\n"
    f"    runpy.run_module({__name__!r}, run_name='__main__', alter_sys=True)\n"
    "except KeyboardInterrupt:\n"
    "    os._exit(130)\n"
)


def worth_it() -> bool:
    """Whether a side process can run beside this one: two or more usable cores, and not a pool's
    daemon (the pool's workers fill the cores already). Whatever the machine's load: measured on two
    cores with 1, 2 and 3 other busy processes, the 10-minute run took 2.1, 2.8 and 3.4 s with its side
    processes against 2.4, 3.7 and 4.6 s without (for 0.15-0.2 s more CPU: the interpreters' start)."""
    import multiprocessing

    from ddr_replay.machine import usable_cores

    return usable_cores() >= 2 and not multiprocessing.current_process().daemon


class SideProcess:
    """A second interpreter that imports ``preload`` (modules; each one's ``preload()`` is called when
    it has one) at once, then runs one ``submit``-ted job; ``result`` waits for it."""

    def __init__(self, preload: Sequence[str]) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (_ROOT, env.get("PYTHONPATH")) if p)
        self._job: tuple[Callable[..., Any], tuple] | None = None
        self._sender: threading.Thread | None = None
        self._send_error: BaseException | None = None
        self._outputs: list[Path] = []
        try:
            self._proc: subprocess.Popen | None = subprocess.Popen(
                [sys.executable, "-c", _BOOT, *preload],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=env,
                start_new_session=True,
            )
        except OSError:  # no process to be had: the job will run here
            self._proc = None

    def submit(self, fn: Callable[..., Any], *args: Any, outputs: Sequence[Path] = ()) -> None:
        """Hands ``fn(*args)`` over (``fn`` a module-level function); returns at once: a thread
        writes the pickled job into the pipe while the side process may still be importing.
        ``outputs``: the files the job may write, removed by ``cancel`` when the side process ends
        without saying what it wrote (interrupted between writing a file and its answer)."""
        self._job = (fn, args)
        self._outputs = [Path(o) for o in outputs]
        if self._proc is None:
            return
        proc = self._proc

        def send() -> None:
            try:
                assert proc.stdin is not None
                pickle.dump((fn.__module__, fn.__qualname__, args), proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                proc.stdin.close()
            except BaseException as err:  # a broken pipe (the process died): the job runs here
                self._send_error = err

        self._sender = threading.Thread(target=send, name="side-process-send", daemon=True)
        self._sender.start()

    def result(self) -> tuple[Any, list[Path], float]:
        """(what the job returned, the files it wrote, its seconds), once it is done."""
        from ddr_replay.outputs import written_files

        assert self._job is not None, "submit a job first"
        answer = self._answer()
        if answer is None:  # no side process, or it died without an answer: the job runs here
            fn, args = self._job
            t0 = time.perf_counter()
            with written_files() as files:
                value = fn(*args)
            return value, list(files), time.perf_counter() - t0
        ok, value, files, seconds = answer
        if not ok:
            raise value
        from ddr_replay.outputs import _record

        try:
            for path in files:  # this process's written_files removes them if the command fails later
                _record(path)
        except BaseException:  # interrupted before they were all handed over: they go now
            for path in {*files, *self._outputs}:
                with contextlib.suppress(OSError):
                    os.unlink(path)
            raise
        return value, files, seconds

    def _answer(self) -> tuple | None:
        """The job's answer, or None (no side process, or it died without one). The process counts
        as done with only once the answer is in: interrupted while waiting, ``cancel`` still stops
        it and removes what it wrote."""
        proc = self._proc
        if proc is None:
            return None
        if self._sender is not None:
            self._sender.join()
        answer = None
        if self._send_error is None:
            assert proc.stdout is not None
            try:
                answer = pickle.load(proc.stdout)
            except (EOFError, pickle.UnpicklingError):
                answer = None
        self._proc = None
        _end(proc, stop=False)
        return answer

    def cancel(self) -> None:
        """Stops the side process (SIGTERM: as Ctrl-C would, its temporary files go) and removes what its job
        wrote: the command failed before it took the result. Nothing when the result was taken."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        _end(proc, stop=True)
        if self._sender is not None:
            self._sender.join()
        if self._job is not None:
            written: list[Path] = list(self._outputs)  # no answer: whatever of the job's files is there
            with contextlib.suppress(Exception):  # an answer that came anyway
                assert proc.stdout is not None
                written += [Path(p) for p in pickle.load(proc.stdout)[2]]
            for path in written:
                with contextlib.suppress(OSError):
                    os.unlink(path)
        _close_pipes(proc)


def _end(proc: subprocess.Popen, *, stop: bool) -> None:
    if stop and proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    if not stop:
        _close_pipes(proc)


def _close_pipes(proc: subprocess.Popen) -> None:
    for pipe in (proc.stdin, proc.stdout):
        if pipe is not None:
            with contextlib.suppress(OSError):
                pipe.close()


def _serve(preload: Sequence[str]) -> int:
    from ddr_replay.outputs import written_files

    answers = os.fdopen(os.dup(1), "wb")  # the answer's channel; what the libraries print goes to stderr
    os.dup2(2, 1)
    for name in preload:
        try:
            module = importlib.import_module(name)
            if hasattr(module, "preload"):
                module.preload()
        except Exception:  # nothing said here: the job meets the same problem and reports it
            break
    try:
        module_name, qualname, args = pickle.load(sys.stdin.buffer)
    except EOFError:  # the command ended (or failed) before its outputs
        return 0
    fn: Any = importlib.import_module(module_name)
    for part in qualname.split("."):
        fn = getattr(fn, part)
    t0 = time.perf_counter()
    try:
        with written_files() as files:
            value = fn(*args)
        answer: tuple = (True, value, files, time.perf_counter() - t0)
    except Exception as err:  # raised in the command's process, as if the job had run there
        answer = (False, err, [], time.perf_counter() - t0)
    try:
        data = pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as err:  # an unpicklable result or exception: said as text
        data = pickle.dumps((False, RuntimeError(f"side process: {answer[1]!r} ({err})"), [], answer[3]))
    answers.write(data)
    answers.close()
    return 0


if __name__ == "__main__":
    from ddr_replay.pipeline.exiting import exit_now

    try:
        code = _serve(sys.argv[1:])
    except KeyboardInterrupt:  # cancel's SIGTERM (see _BOOT), or a SIGINT sent to it: the command reports
        os._exit(130)  # (temporary files went as it unwound; nothing to print, nothing else to run)
    exit_now(code)  # the command waits for this process's end: not for matplotlib's and rerun's teardown
