"""view --serve: the printed address names the web viewer and the gRPC proxy that serves the
recording, both bound to 127.0.0.1; SIGTERM stops the command and the rerun server it started."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlparse

import pytest

LOG = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_fbl_soft.mcap"


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _wait(predicate, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.2)
    return False


@pytest.mark.skipif(sys.platform != "linux", reason="signals and ports as on Linux")
def test_serve_prints_the_address_that_opens_the_recording_and_sigterm_stops_the_server(tmp_path):
    rerun = Path(sys.executable).parent / "rerun"
    if not rerun.exists():
        pytest.skip("the rerun viewer of rerun-sdk is not installed beside this interpreter")
    env = {**os.environ, "PATH": f"{rerun.parent}{os.pathsep}{os.environ.get('PATH', '')}", "TMPDIR": str(tmp_path)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "view", str(LOG), "--serve", "--port", "0"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        line = ""
        end = time.monotonic() + 60
        while time.monotonic() < end and "serving the recording on" not in line:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
        match = re.search(r"(http://127\.0\.0\.1:(\d+)/\?url=\S+)", line)
        assert match, f"no address printed: {line!r}"
        url, web_port = match.group(1), int(match.group(2))
        target = unquote(parse_qs(urlparse(url).query)["url"][0])
        grpc = re.fullmatch(r"rerun\+http://127\.0\.0\.1:(\d+)/proxy", target)
        assert grpc, target  # the viewer connects to the proxy that holds the recording
        grpc_port = int(grpc.group(1))
        assert _wait(lambda: _listening(web_port) and _listening(grpc_port), 60), "the servers never listened"
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
        assert list(tmp_path.glob("ddr-replay-view-*/*.rrd")), "the recording served is a temporary file"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
        assert not list(tmp_path.glob("ddr-replay-view-*")), "the temporary recording outlived the server"
        assert _wait(lambda: not _listening(web_port) and not _listening(grpc_port), 15), "the rerun server outlived it"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
