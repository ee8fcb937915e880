"""Re-export of ``ddr_replay.yamlio`` (the safe loaders moved below every stage, so that ``logs/`` can
use them without importing ``scenario/``)."""

from ddr_replay.yamlio import (  # noqa: F401
    MAX_ALIASES,
    MAX_DEPTH,
    MAX_NODES,
    MAX_TEXT,
    BoundedLoader,
    RosSafeLoader,
    load_config_file,
    load_toml,
    load_yaml,
    read_text,
)
