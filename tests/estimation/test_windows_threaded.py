"""run's windowed pass fuses window k in a thread while it reads window k + 1: the same states, batch
for batch, as the plain loop (``pipeline.estimating.run_ekf_windowed``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ddr_replay.logs import open_log
from ddr_replay.pipeline import log_roles
from ddr_replay.pipeline.estimating import run_ekf_windowed
from ddr_replay.pipeline.running import _fuse_in_windows
from ddr_replay.pipeline.tracks import Tracks
from ddr_replay.scenario.presets import load_preset

LOG = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_intelligent_vo_failure"


@pytest.mark.skipif(not LOG.exists(), reason="sample log absent")
def test_the_threaded_pass_fuses_what_the_plain_loop_fuses(monkeypatch):
    import ddr_replay.pipeline.running as running

    monkeypatch.setattr(running, "WINDOW_S", 7.0)  # many windows
    cfg = load_preset("paper")
    traces: dict[str, list] = {"threaded": [], "plain": []}
    with open_log(LOG) as log:
        roles = log_roles(log)
        threaded = _fuse_in_windows(log, cfg, "fast", roles, Tracks(log, []), traces["threaded"].append)
    with open_log(LOG) as log:
        plain = run_ekf_windowed(log, cfg, roles=roles, seconds=7.0, on_trace=traces["plain"].append)
    assert len(traces["threaded"]) == len(traces["plain"]) > 5
    for a, b in zip(traces["threaded"], traces["plain"], strict=True):
        np.testing.assert_array_equal(a.t_ns, b.t_ns)
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.pose_covariance, b.pose_covariance)
    assert threaded.final() == plain.final()
    assert threaded.sensor_stats() == plain.sensor_stats()
    assert threaded.n_measurements == plain.n_measurements
