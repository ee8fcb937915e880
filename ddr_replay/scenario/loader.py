"""Pick the right loader for an EKF configuration file (or a preset)."""

from __future__ import annotations

from pathlib import Path

from ddr_replay.errors import UsageError
from ddr_replay.scenario.ekf_config import EkfConfig


def chosen_ekf_config(ekf_config=None, ekf_preset: str | None = None, *, default: str = "paper") -> EkfConfig:
    """The EKF a command's ``ekf_config`` FILE or ``ekf_preset`` NAME names (at most one of them), else
    the ``default`` preset."""
    if ekf_config is not None and ekf_preset is not None:
        raise UsageError("give either `ekf_config` FILE or `ekf_preset` NAME, not both")
    if ekf_config is not None:
        return load_ekf_config(ekf_config)
    return load_ekf_config(preset=ekf_preset or default)


def load_ekf_config(path: str | Path | None = None, *, preset: str | None = None, node: str | None = None) -> EkfConfig:
    """A robot_localization parameter file (``ros__parameters``), a native TOML/YAML file, or a preset."""
    from ddr_replay.scenario.native import load_native
    from ddr_replay.scenario.presets import load_preset
    from ddr_replay.scenario.robot_localization import load_robot_localization

    if (path is None) == (preset is None):
        raise UsageError("give either `config` FILE or `preset` NAME")
    if preset is not None:
        if node is not None:
            raise UsageError(f"`node` {node!r}: names a node of a parameter file (`config`), not of a preset")
        return load_preset(preset)
    assert path is not None  # exactly one of path and preset is given
    from ddr_replay.yamlio import read_text

    path = Path(path)
    if path.suffix.lower() == ".toml":
        return load_native(path)
    text = read_text(path)
    if "ros__parameters" in text:
        return load_robot_localization(path, node=node)
    return load_native(path)
