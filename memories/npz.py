"""Reading `.npz` array parts without trusting them.

`numpy.load` believes an archive: a 1 MB part of deflated zeros decompresses to gigabytes, and
an `.npy` header claiming 2**40 elements allocates before it reads. Here the zip directory's
size and entry count are bounded before `zipfile` parses it (`memories.zipdir`), its declared
sizes and every member's `.npy` header are checked against a byte budget *before* anything is
decompressed, and each array is read into a buffer of exactly the size its header implies, in
pieces of at most `inflate.PIECE` bytes (`ZipExtFile.readinto` would read the whole rest into a
temporary first: twice the memory), from a member stream that zipfile itself stops at the
declared size. So one upload costs at most `max_bytes` of array memory plus one piece, whatever
the archive says or holds; `declared_bytes` tells the caller that figure before any reading.
"""

from __future__ import annotations

import io
import lzma
import math
import struct
import zipfile
import zlib
from typing import BinaryIO

import numpy as np
from numpy.lib import format as npy

from memories import zipdir
from memories.inflate import PIECE
from memories.validation import InvalidMemory, TooLarge, Violation

#: members one archive may hold, and the largest `.npy` header accepted
MAX_MEMBERS = 4096
MAX_HEADER = 10_000
TITLE = "Invalid array part"
#: what a damaged archive raises from zipfile, zlib, bz2/lzma and numpy's header parser
#: (NotImplementedError is zipfile's answer to an unsupported compression method: a refusal
#: of the client's archive, not a stub of ours)
UNREADABLE = (
    zipfile.BadZipFile,
    zlib.error,
    lzma.LZMAError,
    struct.error,
    OSError,
    EOFError,
    ValueError,
    TypeError,
    OverflowError,
    NotImplementedError,
    RuntimeError,
    KeyError,
    IndexError,
)


def _refuse(name: str, detail: str) -> InvalidMemory:
    return InvalidMemory([Violation("", f"part {name!r}: {detail}")], TITLE)


def _too_large(name: str, size: int, budget: int, setting: str) -> TooLarge:
    detail = f"part {name!r} decompresses to {size} bytes; the upload may hold {budget} bytes of arrays ({setting})"
    return TooLarge([Violation("", detail)], "Arrays too large")


def _header(f: BinaryIO, name: str, member: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    try:
        version = npy.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = npy.read_array_header_1_0(f, max_header_size=MAX_HEADER)
        elif version == (2, 0):
            shape, fortran, dtype = npy.read_array_header_2_0(f, max_header_size=MAX_HEADER)
        else:
            raise ValueError(f".npy format {version[0]}.{version[1]} is not supported")
    except (*UNREADABLE, SyntaxError) as exc:
        raise _refuse(name, f"{member!r} is not a readable .npy array: {exc}") from exc
    if dtype.hasobject or dtype.itemsize == 0:
        raise _refuse(name, f"{member!r} holds dtype {dtype} (only numbers are accepted)")
    if any(int(n) < 0 for n in shape):
        raise _refuse(name, f"{member!r} has a negative dimension in shape {shape}")
    return tuple(int(n) for n in shape), fortran, dtype


def _open(data: bytes | BinaryIO, name: str) -> zipfile.ZipFile:
    source = io.BytesIO(data) if isinstance(data, bytes | bytearray) else data
    try:
        zipdir.check(source, f"part {name!r}", MAX_MEMBERS)
        archive = zipfile.ZipFile(source)
    except InvalidMemory as exc:
        raise InvalidMemory(exc.problems, TITLE) from exc
    except UNREADABLE as exc:
        raise _refuse(name, f"not a readable .npz archive: {exc}") from exc
    members = archive.infolist()
    if len(members) > MAX_MEMBERS:
        archive.close()
        raise _refuse(name, f"{len(members)} members (at most {MAX_MEMBERS})")
    return archive


def declared_bytes(data: bytes | BinaryIO, name: str) -> int:
    """What an `.npz` part says it decompresses to (its directory's sizes), nothing decompressed."""
    with _open(data, name) as archive:
        return sum(m.file_size for m in archive.infolist())


def read_npz(
    data: bytes | BinaryIO, name: str, max_bytes: int, setting: str = "ROBOMEMORY_MAX_NPZ_BYTES"
) -> dict[str, np.ndarray]:
    """Arrays of an `.npz` part (a file is read in place), at most `max_bytes` of them in all
    (`setting` names the bound to raise)."""
    with _open(data, name) as archive:
        members = archive.infolist()
        declared = sum(m.file_size for m in members)
        if declared > max_bytes:
            raise _too_large(name, declared, max_bytes, setting)
        out: dict[str, np.ndarray] = {}
        for member in members:
            if not member.filename:  # `is_dir` itself fails on it
                raise _refuse(name, "a member without a name")
            if member.is_dir():
                continue
            if not member.filename.endswith(".npy"):
                raise _refuse(name, f"{member.filename!r} is not an .npy array")
            if member.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                # zipfile decompresses bzip2 and lzma reads without a bound; numpy writes neither
                raise _refuse(
                    name,
                    f"{member.filename!r} is compressed with method {member.compress_type} "
                    "(stored and deflate are read, as numpy writes them)",
                )
            out[member.filename[: -len(".npy")]] = _read_member(archive, member, name)
    return out


def _read_member(archive: zipfile.ZipFile, member: zipfile.ZipInfo, name: str) -> np.ndarray:
    try:
        with archive.open(member) as f:
            shape, fortran, dtype = _header(f, name, member.filename)
            nbytes = math.prod(shape) * dtype.itemsize
            if nbytes > member.file_size:
                raise _refuse(name, f"{member.filename!r} claims {nbytes} bytes of data but holds {member.file_size}")
            arr = np.empty(math.prod(shape), dtype=dtype)
            view = memoryview(arr).cast("B")
            got = 0
            while got < nbytes:
                piece = f.read(min(PIECE, nbytes - got))
                n = len(piece)
                view[got : got + n] = piece
                if not n:
                    raise _refuse(name, f"{member.filename!r} is truncated ({got} of {nbytes} bytes)")
                got += n
    except InvalidMemory:
        raise
    except UNREADABLE as exc:
        raise _refuse(name, f"{member.filename!r} cannot be read: {exc}") from exc
    return arr.reshape(shape, order="F" if fortran else "C")
