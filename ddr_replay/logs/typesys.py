"""Where a topic's message definition comes from, in order of trust.

1. The definition stored in the log (rosbag2 ``message_definitions``, MCAP schema, ROS 1 connection).
2. A ROS distribution typestore (``--distro``; else the distro the log's metadata names; else humble for
   ROS 2 and noetic for ROS 1), completed by the irobot_create_msgs definitions this project ships.
3. ``.msg`` files the user points to (``--msg-path DIR``, holding ``<package>/msg/<Type>.msg``).

A candidate is accepted only if it decodes the topic's first message: an embedded definition can be
wrong (rosbag2's own talker fixture stores a wrong ``rcl_interfaces/msg/Log``), and then the next source
decodes it. rosbags parses the definitions; nothing read from a log is evaluated by this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ddr_replay.errors import UsageError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

ROS2_DISTROS = ("dashing", "eloquent", "foxy", "galactic", "humble", "iron", "jazzy", "kilted", "lyrical")
ROS1_DISTROS = ("noetic",)
DEFAULT_ROS2_DISTRO = "humble"
DEFAULT_ROS1_DISTRO = "noetic"
BUNDLED_MSGS = Path(__file__).parent / "msgs"


def normalize_msgtype(name: str) -> str:
    """``std_msgs/String`` -> ``std_msgs/msg/String``; names with an interface kind stay as they are."""
    parts = name.strip().strip("/").split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return "/".join(parts)


def is_service_event(msgtype: str) -> bool:
    """Service introspection topics (Iron and later) carry ``pkg/srv/Name_Event`` built from ``.srv``."""
    return "/srv/" in msgtype


@dataclass(frozen=True)
class Decoder:
    """Deserializes one topic's messages into rosbags message objects."""

    msgtype: str
    typestore: Typestore
    ros1: bool
    source: str  # "log", "<distro> typestore", "irobot_create_msgs (bundled)", "--msg-path DIR"

    def deserialize(self, raw: bytes | memoryview) -> object:
        if self.ros1:
            return self.typestore.deserialize_ros1(raw, self.msgtype)
        return self.typestore.deserialize_cdr(raw, self.msgtype)


def _store_enum(distro: str):  # -> rosbags Stores member
    from rosbags.typesys import Stores

    return Stores(f"ros1_{distro}" if distro in ROS1_DISTROS else f"ros2_{distro}")


def check_distro(distro: str | None) -> str | None:
    if distro is None:
        return None
    d = distro.strip().lower()
    if d not in ROS2_DISTROS + ROS1_DISTROS:
        known = ", ".join(ROS2_DISTROS + ROS1_DISTROS)
        raise UsageError(f"`distro` {distro!r} is not a ROS distribution rosbags knows ({known})")
    return d


def _read_msg_dir(root: Path) -> dict[str, tuple[str, Path]]:
    """``<package>/msg/<Type>.msg`` files under ``root`` -> {type name: (text, file)}."""
    found: dict[str, tuple[str, Path]] = {}
    for path in sorted(root.rglob("*.msg")):
        if path.parent.name != "msg":
            continue
        name = f"{path.parent.parent.name}/msg/{path.stem}"
        found.setdefault(name, (path.read_text(encoding="utf-8", errors="replace"), path))
    return found


def load_msg_paths(msg_paths: Sequence[Path]) -> dict[str, tuple[str, str]]:
    """User ``.msg`` directories -> {type name: (text, source label)}; a bad directory is an error."""
    types: dict[str, tuple[str, str]] = {}
    for root in msg_paths:
        root = Path(root)
        if not root.is_dir():
            raise UsageError(f"`msg_paths` {root}: not a directory")
        found = _read_msg_dir(root)
        if not found:
            raise UsageError(f"`msg_paths` {root}: holds no <package>/msg/<Type>.msg files")
        for name, (text, _path) in found.items():
            types.setdefault(name, (text, f"--msg-path {root}"))
    return types


def _parse_definitions(text: str, msgtype: str, fmt: str):  # -> rosbags Typesdict
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if fmt == "idl":
        sep = "=" * 80 + "\n"
        typs: dict = {}
        if text.startswith(f"{sep}IDL: "):
            for block in text.split(sep)[1:]:
                _hdr, idl = block.split("\n", 1)
                typs.update(get_types_from_idl(idl))
        else:
            typs.update(get_types_from_idl(text))
        return typs
    return get_types_from_msg(text, msgtype)


class TypeResolver:
    """Finds a working decoder for each (type, stored definition) of one log."""

    def __init__(self, *, ros1: bool, distro: str | None, msg_types: dict[str, tuple[str, str]]) -> None:
        self.ros1 = ros1
        if distro is not None and (distro in ROS1_DISTROS) != ros1:
            distro = None  # a ROS 2 distro says nothing about a ROS 1 log, and vice versa
        self.distro = distro or (DEFAULT_ROS1_DISTRO if ros1 else DEFAULT_ROS2_DISTRO)
        self._msg_types = msg_types
        self._fallback: Typestore | None = None
        self._sources: dict[str, str] = {}
        self._stored: dict[tuple[str, str, str], Typestore | Exception] = {}

    def _fallback_store(self) -> Typestore:
        """Distro typestore plus the bundled and user types it lacks (the distro wins on conflicts)."""
        if self._fallback is None:
            from rosbags.typesys import get_types_from_msg, get_typestore

            store = get_typestore(_store_enum(self.distro))
            label = f"{self.distro} typestore"
            self._sources = dict.fromkeys(store.fielddefs, label)
            extra: dict[str, tuple[str, str]] = {}
            for name, (text, _p) in _read_msg_dir(BUNDLED_MSGS).items():
                extra[name] = (text, f"{name.split('/')[0]} (bundled)")
            extra.update({k: v for k, v in self._msg_types.items() if k not in extra})
            parsed: dict = {}
            for name, (text, label) in extra.items():
                if name in store.fielddefs:
                    continue
                try:
                    parsed.update(get_types_from_msg(text, name))
                    self._sources[name] = label
                except Exception:  # a broken user file must not hide the others
                    continue
            try:
                store.register(parsed)  # at once, so types may refer to each other in any order
            except Exception:
                for name, typ in parsed.items():
                    try:
                        store.register({name: typ})
                    except Exception:
                        self._sources.pop(name, None)
            self._fallback = store
        return self._fallback

    def _stored_store(self, msgtype: str, text: str, fmt: str) -> Typestore | Exception:
        key = (msgtype, fmt, text)
        if key not in self._stored:
            from rosbags.typesys import Stores, get_typestore

            store = get_typestore(Stores.EMPTY)
            try:
                store.register(_parse_definitions(text, msgtype, fmt))
                _check_complete(store, msgtype)
                self._stored[key] = store
            except Exception as err:  # rosbags raises many kinds on bad text
                self._stored[key] = err
        return self._stored[key]

    def resolve(
        self, msgtype: str, definition: str, definition_format: str, sample: bytes | None
    ) -> tuple[Decoder | None, str | None]:
        """A decoder that decodes ``sample`` (or just knows the type when there is none), and a note.

        The note says what went wrong on the way (a wrong stored definition) or, with no decoder, what
        is missing and how to supply it.
        """
        notes: list[str] = []
        tried = 0

        def candidates():
            # The stored definition first; the distro typestore (0.1 s to import) only when it is needed.
            nonlocal tried
            # An empty stored definition is a type without fields (test_msgs/msg/Empty): taken at its
            # word only for messages that small (the CDR header, a dummy byte, padding).
            empty_ok = definition_format == "msg" and (sample is None or len(sample) <= 8)
            if (definition or empty_ok) and definition_format in ("msg", "idl"):
                store = self._stored_store(msgtype, definition, definition_format)
                if isinstance(store, Exception):
                    notes.append(f"stored definition of {msgtype} is incomplete or does not parse ({_short(store)})")
                else:
                    tried += 1
                    yield Decoder(msgtype, store, self.ros1, "log")
            fallback = self._fallback_store()
            if msgtype in fallback.fielddefs:
                tried += 1
                yield Decoder(msgtype, fallback, self.ros1, self._sources.get(msgtype, ""))

        for decoder in candidates():
            if sample is None:
                return decoder, "; ".join(notes) or None
            try:
                _check_decodes(decoder, sample)
            except Exception as err:  # SerdeError, struct.error, IndexError, ...
                if decoder.source == "log":
                    notes.append(f"stored definition of {msgtype} is wrong ({_short(err)})")
                else:
                    notes.append(f"{decoder.source} definition of {msgtype} fails ({_short(err)})")
                continue
            if notes:
                notes.append(f"decoded with the {decoder.source} definition")
            return decoder, "; ".join(notes) or None
        if not tried:
            hint = f"; pass --msg-path DIR with DIR/{msgtype}.msg" if "/msg/" in msgtype else ""
            notes.append(
                f"no definition of {msgtype}: not stored in the log and not in the {self.distro} typestore{hint}"
            )
        return None, "; ".join(notes)


def _check_complete(store: Typestore, msgtype: str) -> None:
    """A KeyError naming the first type ``msgtype`` refers to that ``store`` lacks. (rosbags'
    ``get_msgdef`` finds the same, but generates every (de)serializer of the type tree to do so,
    15-25 ms a type, which only decoding one message at a time needs; it runs then, lazily.)"""
    seen: set[str] = set()

    def walk(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        for _field, (node, desc) in store.fielddefs[name][1]:
            item: Any = (node, desc)
            while int(item[0]) in (3, 4):  # ARRAY, SEQUENCE: ((node, desc), bound)
                item = item[1][0]
            if int(item[0]) == 2:  # NAME
                walk(item[1])

    walk(msgtype)


def _check_decodes(decoder: Decoder, sample: bytes) -> None:
    """Raise unless ``sample`` decodes: laid out exactly by the bulk decoder's walk of the definition
    (``columns.plan_layout``, no code generated), else by rosbags' deserializer."""
    from ddr_replay.logs.columns import plan_layout

    if plan_layout(decoder, bytes(sample)) is None:
        decoder.deserialize(sample)


def _short(err: Exception) -> str:
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return text[:160]


def writer_typestore(distro: str = DEFAULT_ROS2_DISTRO) -> Typestore:
    """The distro typestore plus the bundled irobot_create_msgs types: what writing a Create3 log needs."""
    return TypeResolver(ros1=distro in ROS1_DISTROS, distro=distro, msg_types={})._fallback_store()
