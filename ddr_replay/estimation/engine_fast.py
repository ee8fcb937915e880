"""The fast engine: the same filter as ``engine_filterpy``, compiled with numba.

One compiled loop runs every event of the schedule. The update uses that H only selects states:
``(I - KH) P (I - KH)^T + K R K^T`` is formed from ``P[idx, :]`` and ``K`` without 15 x 15 products, which
is the Joseph form exactly, not the short form. Tests hold it to the reference engine at 1e-9.
numba compiles ``_fast_kernel`` on first use (a few seconds) and caches it on disk afterwards; later
processes run that machine code without importing numba (``_kernel_image``) when nothing changed.
"""

from __future__ import annotations

import numpy as np

from ddr_replay.estimation import _kernel_image
from ddr_replay.estimation.engine_common import EngineResult, ProcessInputs
from ddr_replay.estimation.kernel_args import Control, Events, Model, Outputs, Rows
from ddr_replay.estimation.measurement import Measurements
from ddr_replay.estimation.schedule import Schedule
from ddr_replay.estimation.state import TWO_D_INDICES, TWO_D_VARIANCE

_TWO_D = np.array(TWO_D_INDICES, np.int64)


def run(meas: Measurements, schedule: Schedule, inputs: ProcessInputs) -> EngineResult:
    e = len(schedule)
    r = EngineResult.allocate(e, len(meas), int(schedule.output.sum()))
    x = np.array(inputs.x0, dtype=float, order="C", copy=True)
    P = np.array(inputs.P0, dtype=float, order="C", copy=True)  # one compiled signature: C order always
    c = inputs.control
    if c is None:
        cmds = np.zeros((e, 6))
        ctrl = Control(False, np.zeros(6, bool), *(np.zeros(6),) * 4)
    else:
        cmds = np.ascontiguousarray(c.command, float)
        ctrl = Control(
            True,
            np.asarray(c.config, bool),
            np.asarray(c.acc_lim, float),
            np.asarray(c.acc_gain, float),
            np.asarray(c.dec_lim, float),
            np.asarray(c.dec_gain, float),
        )
    args = (
        Events(schedule.kind, schedule.index, schedule.t_ns, schedule.output, cmds),
        Rows(
            np.ascontiguousarray(meas.z),
            np.ascontiguousarray(meas.mask),
            np.ascontiguousarray(meas.block),
            meas.part,
            meas.two_d,
            meas.threshold2,
            np.ascontiguousarray(meas.lever),
            meas.gravity_from_state,
        ),
        Model(
            np.ascontiguousarray(inputs.Q, float), bool(inputs.dynamic_q), float(inputs.gravity), _TWO_D, TWO_D_VARIANCE
        ),
        ctrl,
        x,
        P,
        bool(inputs.initialized),
        np.int64(inputs.last_t_ns),
        Outputs(
            r.t_ns, r.x, r.p_diag, r.output_event, r.pose_cov, r.twist_cov, r.status, r.nis, r.innovation, r.logdet_s
        ),
    )
    r.initialized, r.last_t_ns = _call_kernel(args)
    r.final_x, r.final_P = x, P
    return r


def _call_kernel(args: tuple) -> tuple[bool, int]:
    """The kernel's saved machine code where it takes these argument types; numba otherwise."""
    image = _kernel_image.load("kernel")
    if image is not None and tuple(_kernel_image.signature(a) for a in args) == image[1]:
        initialized, last = image[0](*args)
    else:
        from ddr_replay.estimation._fast_kernel import kernel

        initialized, last = kernel(*args)
        _kernel_image.save("kernel", kernel, args)
    return bool(initialized), int(last)
