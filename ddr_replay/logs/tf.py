"""Re-export of ``ddr_replay.transforms``: the TF math works on ``TransformSamples`` records and lives
below every stage, so that ``estimation/`` can look transforms up without importing ``logs/``."""

from ddr_replay.transforms import EXTRAPOLATION_TOLERANCE_NS, TransformBuffer  # noqa: F401
