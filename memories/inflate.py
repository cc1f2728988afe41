"""Decompression that never believes a header: streamed, piece by piece, against one byte budget.

A compressed input says nothing true about what it expands to: a 27 KB bz2 chunk can hold
2.5 GB, a 1 MB deflate member 1 GB of zeros. So nothing here decompresses "the whole thing":
`pieces` yields at most `PIECE` bytes of output at a time from a stream of compressed blocks,
and every consumer charges what it got to a `Budget` before it asks for more. A budget is the
smaller of an absolute bound and `ratio` times the compressed bytes the upload brought plus a
fixed `allowance`: one upload may decompress to a small multiple of its size plus a constant,
so a bomb is refused after at most that much work, whatever its codec or nesting.

Codecs are a registry (`CODECS`) of incremental decompressors with the standard library's
`decompress(data, max_length)` / `needs_input` / `eof` / `unused_data` interface: bz2, lz4
frames, zstd, gzip/zlib, xz.
"""

from __future__ import annotations

import bz2
import lzma
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, BinaryIO

from memories.validation import TooLarge, Violation

#: largest piece of output one step yields (and of input one step reads)
PIECE = 1 << 20
TITLE = "Decompresses too far"
UNBOUNDED = 1 << 62


def _lz4() -> Any:
    import lz4.frame

    return lz4.frame.LZ4FrameDecompressor()


def _zstd() -> Any:
    try:
        from compression import zstd  # type: ignore[import-not-found]  # Python >= 3.14
    except ImportError:
        from backports import zstd  # type: ignore[import-not-found,no-redef]
    return zstd.ZstdDecompressor()


#: codec name -> a fresh incremental decompressor (one frame or stream; `pieces` chains them)
CODECS: dict[str, Callable[[], Any]] = {
    "bz2": bz2.BZ2Decompressor,
    "lz4": _lz4,
    "zstd": _zstd,
    "xz": lzma.LZMADecompressor,
}


class UnknownCodec(ValueError):
    pass


class Busy(Exception):
    """The process holds too much for other uploads right now: try again later (a 503 upstream)."""

    def __init__(self, detail: str, retry_after: float = 2.0) -> None:
        super().__init__(detail)
        self.retry_after = retry_after


def pieces(codec: str, blocks: Iterable[bytes], piece: int = PIECE) -> Iterator[bytes]:
    """The decompressed output of `blocks` (the compressed stream, in any cut), at most `piece`
    bytes at a time; concatenated frames or streams are followed as the one-shot functions do."""
    make = CODECS.get(codec)
    if make is None:
        raise UnknownCodec(codec)
    d = make()
    for block in blocks:
        data = block
        while data:
            out = d.decompress(data, piece)
            data = b""
            if out:
                yield out
            while not d.eof and not d.needs_input:
                out = d.decompress(b"", piece)
                if out:
                    yield out
            if d.eof:
                data = d.unused_data
                d = make()


def blocks_of(f: BinaryIO, size: int | None = None, block: int = PIECE) -> Iterator[bytes]:
    """`size` bytes (None: all that is left) of a file, `block` bytes at a time."""
    left = size
    while left is None or left > 0:
        data = f.read(block if left is None else min(block, left))
        if not data:
            return
        if left is not None:
            left -= len(data)
        yield data


@dataclass
class Budget:
    """Bytes one upload may decompress (or unpack) to, charged as they appear.

    `limit` is `min(most, ratio * compressed + allowance)`; `setting` names what to raise."""

    limit: int
    setting: str
    used: int = 0

    @classmethod
    def of(
        cls,
        compressed: int,
        *,
        most: int | None,
        ratio: float | None,
        allowance: int,
        most_setting: str = "ROBOMEMORY_MAX_DECOMPRESSED_BYTES",
        ratio_setting: str = "ROBOMEMORY_MAX_DECOMPRESSION_RATIO",
    ) -> Budget:
        """The budget of an upload of `compressed` bytes (None: that bound does not apply),
        naming the setting that binds."""
        bounds = [] if most is None else [(most, most_setting)]
        if ratio is not None:
            bounds.append((int(ratio * compressed) + allowance, ratio_setting))
        if not bounds:
            return cls(UNBOUNDED, most_setting)
        limit, setting = min(bounds)
        return cls(limit, setting)

    @property
    def bounded(self) -> bool:
        return self.limit < UNBOUNDED

    @property
    def left(self) -> int:
        return self.limit - self.used

    def take(self, n: int, what: str, where: str = "") -> None:
        """Charge `n` bytes of `what` (a TooLarge, a 413, once the budget is spent)."""
        self.used += n
        if self.used > self.limit:
            raise self.exceeded(what, where)

    def check(self, n: int, what: str, where: str = "") -> None:
        """Refuse before any work when `n` declared bytes would not fit."""
        if self.used + n > self.limit:
            raise self.exceeded(what, where, declared=n)

    def exceeded(self, what: str, where: str = "", declared: int | None = None) -> TooLarge:
        said = f" declares {declared} bytes and" if declared is not None else ""
        detail = (
            f"{what}{said} decompresses beyond the {self.limit} bytes this upload may expand to ({self.setting}; "
            "an upload may decompress to a bounded multiple of its size plus a constant); nothing stored"
        )
        return TooLarge([Violation(where, detail)], TITLE)


def drain(
    codec: str, blocks: Iterable[bytes], budget: Budget, what: str, *, most: int | None = None, where: str = ""
) -> int:
    """Decompress and discard, charging `budget`: the size `blocks` expand to (a TooLarge as soon
    as it passes the budget or `most`, the bound of this one stream)."""
    total = 0
    for out in pieces(codec, blocks):
        total += len(out)
        if most is not None and total > most:
            raise TooLarge(
                [Violation(where, f"{what} decompresses to more than {most} bytes, the most one may hold")], TITLE
            )
        budget.take(len(out), what, where)
    return total


def copy_into(src: BinaryIO, dst: BinaryIO, budget: Budget, what: str, where: str = "") -> int:
    """Copy a (decompressing) file object into `dst` piece by piece, charging `budget` first."""
    total = 0
    while True:
        data = src.read(min(PIECE, max(budget.left, 0) + 1))
        if not data:
            return total
        budget.take(len(data), what, where)
        dst.write(data)
        total += len(data)
