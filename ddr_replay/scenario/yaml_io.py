"""Safe YAML loading with ROS's number rules.

PyYAML follows YAML 1.1, where ``1e-9`` (no dot) is a string; ROS 2's parameter parser reads it as a
double, and robot_localization's own files write covariances that way. This loader is PyYAML's
SafeLoader (no object construction, nothing evaluated) with that one float form added.
"""

from __future__ import annotations

import re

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
