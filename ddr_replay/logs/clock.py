"""Re-export of ``ddr_replay.timebase``: the clock arithmetic works on records and lives below every
stage, so that ``estimation/`` can use it without importing ``logs/``."""

from ddr_replay.timebase import (  # noqa: F401
    DOMAIN_TOLERANCE_NS,
    domain_note,
    median_ns,
    offset_ns,
    order_by,
    to_common_clock,
)
