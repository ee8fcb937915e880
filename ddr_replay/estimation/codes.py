"""The integer codes both engines write and the replay reads: a measurement's status and an event's
kind. The numba kernel (``_fast_kernel``) compares plain ints, so it uses the module constants
below, which are these enums' values; everything else may use the enums."""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    """What the filter did with a measurement (``EngineResult.status``)."""

    PENDING = 0  # not fused: the timer emulation ended before its stamp
    USED = 1  # fused after the Mahalanobis gate passed it
    REJECTED = 2  # the gate rejected it
    INITIALIZED = 3  # it set the state (the first measurement of an uninitialised filter)
    EMPTY = 4  # nothing finite was left to fuse


class Event(IntEnum):
    """What a schedule event is (``Schedule.kind``)."""

    MEASUREMENT = 0
    PREDICT = 1  # a timer tick: predict to it (and publish)


STATUS_PENDING, STATUS_USED, STATUS_REJECTED, STATUS_INITIALIZED, STATUS_EMPTY = (int(s) for s in Status)
EVENT_MEASUREMENT, EVENT_PREDICT = (int(e) for e in Event)
JUDGED = (Status.USED, Status.REJECTED)  # the gate judged them (their innovations and NIS are known)
FUSED = (Status.USED, Status.INITIALIZED)  # they went into the state
