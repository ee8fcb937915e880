"""Safe YAML loading with ROS's number rules.

PyYAML follows YAML 1.1, where ``1e-9`` (no dot) is a string; ROS 2's parameter parser reads it as a
double, and robot_localization's own files write covariances that way. This loader is PyYAML's
SafeLoader (no object construction, nothing evaluated) with that one float form added.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml


class RosSafeLoader(yaml.SafeLoader):
    pass


RosSafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def load_yaml(text: str):
    return yaml.load(text, Loader=RosSafeLoader)  # noqa: S506 - a SafeLoader subclass


def load_config_file(path: str | Path):
    """The document of a configuration file: TOML for ``.toml``, else safe YAML. A missing or
    unreadable file and a syntax error are one-line ConfigErrors naming the file."""
    import tomllib

    from ddr_replay.errors import ConfigError

    path = Path(path)
    if not path.is_file():
        raise ConfigError("no such file", path=path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read ({getattr(err, 'strerror', None) or err})", path=path) from None
    if path.suffix.lower() == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"not valid TOML ({err})", path=path) from None
    try:
        return load_yaml(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"not valid YAML ({str(err).splitlines()[0]})", path=path) from None
