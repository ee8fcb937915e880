"""Safe loading of YAML, TOML and JSON documents, the one way every file the program reads is loaded.

PyYAML follows YAML 1.1, where ``1e-9`` (no dot) is a string; ROS 2's parameter parser reads it as a
double, and robot_localization's own files write covariances that way. ``load_yaml`` is PyYAML's
SafeLoader (no object construction, nothing evaluated) with that one float form added, and with
bounds for untrusted input (a metadata.yaml, a parameter file from elsewhere):

- at most ``MAX_TEXT`` characters;
- nesting at most ``MAX_DEPTH`` deep (a deeper document would overflow the stack);
- aliases: at most ``MAX_ALIASES`` of them, expanding to at most ``MAX_NODES`` nodes in all (an
  "alias bomb" of a few hundred bytes otherwise expands to gigabytes), and none to a node that
  contains itself.

Every failure, of syntax or of a bound, is a ``ConfigError`` naming the file (or ``where``).
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from ddr_replay.errors import ConfigError

MAX_TEXT = 16 * 1024 * 1024  # characters of one document
MAX_DEPTH = 64
MAX_ALIASES = 1000
MAX_NODES = 200_000  # nodes of the document once its aliases are expanded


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


class _LimitError(yaml.YAMLError):
    pass


class BoundedLoader(RosSafeLoader):
    """RosSafeLoader that counts, while composing, the depth and the nodes aliases expand to."""

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0  # nodes so far, each alias counted as the size of what it names
        self._aliases = 0
        self._sizes: dict[int, int] = {}  # id(node) -> expanded size, once the node is complete

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            target = self.anchors.get(self.peek_event().anchor)
            if target is not None:
                self._aliases += 1
                if self._aliases > MAX_ALIASES:
                    raise _LimitError(f"more than {MAX_ALIASES} aliases; refused")
                if id(target) not in self._sizes:
                    raise _LimitError("an alias to a node that contains it (a recursive document); refused")
                self._nodes += self._sizes[id(target)]
                if self._nodes > MAX_NODES:
                    raise _LimitError(f"aliases expand it to more than {MAX_NODES} nodes (an alias bomb?); refused")
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _LimitError(f"nested deeper than {MAX_DEPTH} levels; refused")
        before = self._nodes
        self._nodes += 1
        if self._nodes > MAX_NODES:
            raise _LimitError(f"more than {MAX_NODES} nodes; refused")
        node = super().compose_node(parent, index)
        self._depth -= 1
        self._sizes[id(node)] = self._nodes - before
        return node


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def load_yaml(text: str, *, where: str = "YAML", path: str | Path | None = None):
    """The document of ``text`` (safe, bounded); a ConfigError naming ``path`` / ``where`` otherwise."""
    if len(text) > MAX_TEXT:
        raise ConfigError(f"{where}: {len(text)} characters, more than the {MAX_TEXT} allowed; refused", path=path)
    try:
        return yaml.load(text, Loader=BoundedLoader)  # a SafeLoader subclass
    except _LimitError as err:
        raise ConfigError(f"{where}: {err}", path=path) from None
    except yaml.YAMLError as err:
        raise ConfigError(f"not valid YAML ({_first_line(err)})", path=path) from None
    except RecursionError:
        raise ConfigError(f"{where}: nested too deeply; refused", path=path) from None
    except (ValueError, TypeError, OverflowError, AttributeError) as err:  # e.g. a timestamp 2020-13-45
        raise ConfigError(f"not valid YAML ({_first_line(err)})", path=path) from None


def load_toml(text: str, *, where: str = "TOML", path: str | Path | None = None):
    import tomllib

    from ddr_replay.jsonio import check_depth

    if len(text) > MAX_TEXT:
        raise ConfigError(f"{where}: {len(text)} characters, more than the {MAX_TEXT} allowed; refused", path=path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML ({_first_line(err)})", path=path) from None
    except RecursionError:
        raise ConfigError(f"{where}: nested too deeply; refused", path=path) from None
    check_depth(doc, where, limit=MAX_DEPTH, path=path)
    return doc


def read_text(path: str | Path, *, limit: int = MAX_TEXT) -> str:
    """The text of a file the program was given, refusing one larger than ``limit`` bytes before
    reading it. Missing, unreadable or not UTF-8: a ConfigError naming the file."""
    path = Path(path)
    if not path.is_file():
        if path.is_dir():
            raise ConfigError("is a folder, not a file", path=path)
        if path.exists():  # a fifo would block the read, a device never ends
            raise ConfigError("is not a regular file (a fifo, a device or a socket)", path=path)
        raise ConfigError("no such file", path=path)
    try:
        size = path.stat().st_size
        if size > limit:
            raise ConfigError(f"{size} bytes, more than the {limit} a configuration file may have; refused", path=path)
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read ({getattr(err, 'strerror', None) or err})", path=path) from None


def load_config_file(path: str | Path):
    """The document of a configuration file: TOML for ``.toml``, JSON for ``.json``, else safe YAML.
    A missing or unreadable file, a syntax error and a broken bound are one-line ConfigErrors naming
    the file."""
    path = Path(path)
    text = read_text(path)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return load_toml(text, where="document", path=path)
    if suffix == ".json":
        from ddr_replay.jsonio import loads

        return loads(text, "document", path=path)
    return load_yaml(text, where="document", path=path)
