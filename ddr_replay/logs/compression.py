"""zstd, the one compression rosbag2 writes: whole storage files (``x.db3.zstd``) and single messages."""

from __future__ import annotations

import functools
import shutil
from pathlib import Path
from types import ModuleType

from ddr_replay.logs.detect import sniff


@functools.cache
def zstd_module() -> ModuleType:
    """The standard library's zstd (Python 3.14+), else its backport (a dependency of rosbags)."""
    try:
        from compression import zstd  # Python 3.14+
    except ImportError:
        from backports import zstd  # rosbags' own dependency before 3.14
    return zstd


@functools.cache
def _message_decompressor():
    import zstandard  # mcap's dependency: one reusable context, 40x faster per message than a new one

    return zstandard.ZstdDecompressor()


class DecompressionError(ValueError):
    """A message's bytes are not a zstd frame (damage): the caller names the topic."""


def decompress_message(data: bytes) -> bytes:
    """One zstd frame of a per-message compressed bag; :class:`DecompressionError` when it is damaged."""
    import zstandard

    try:
        result: bytes = _message_decompressor().decompress(data)
    except zstandard.ZstdError:  # a frame without its content size (streamed): the general reader
        try:
            result = zstd_module().decompress(data)
        except Exception as err:  # ZstdError of either module, or EOFError of a cut frame
            raise DecompressionError(f"{type(err).__name__}: {err}") from None
    return result


def decompress_files(files: list[Path], tmpdir: Path) -> list[Path]:
    """File-compressed bags: each ``x.db3.zstd`` is decompressed into ``tmpdir`` (never beside the input)."""
    zstd = zstd_module()
    out = []
    for path in files:
        if sniff(path) != "zstd":
            out.append(path)
            continue
        target = tmpdir / path.name.removesuffix(".zstd")
        with path.open("rb") as src, zstd.open(src, "rb") as zin, target.open("wb") as dst:
            shutil.copyfileobj(zin, dst)
        out.append(target)
    return out
