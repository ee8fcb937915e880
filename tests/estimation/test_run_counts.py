"""Counts the summaries take from a replay without building its trace agree with the trace."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ddr_replay.logs import open_log
from ddr_replay.pipeline.estimating import run_ekf
from ddr_replay.scenario.presets import load_preset

LOG = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_fbl_soft.mcap"


@pytest.mark.skipif(not LOG.exists(), reason="sample log absent")
@pytest.mark.parametrize("timer", [True, False])
def test_published_count_is_the_traces(timer):
    cfg = dataclasses.replace(load_preset("paper"), emulate_timer=timer)
    with open_log(LOG) as log:
        run = run_ekf(log, cfg)
    assert run.n_published() == int(run.trace().published.sum()) > 100
    # an output event before the filter has a state (NaN) is not in the trace, nor counted
    first = int(run.result.output_event[0])
    run.result.x[first] = np.nan
    run._trace = None
    assert run.n_published() == int(run.trace().published.sum()) == len(run.result.output_event) - 1
