"""A zipped or tarred bag folder unpacked within bounds: size, member count, names, kinds.

An archive is believed in nothing. Zip: the central directory is bounded before `zipfile`
parses it (`memories.zipdir`), the declared sizes are checked against the upload's byte budget
before anything is written, and each member is copied piece by piece, charged first (zipfile
itself stops a member at its declared size). Tar: a compressed tar is first unpacked to one
plain scratch file, charged as it is written; `tarfile` then reads it through `_Guarded`, which
refuses any single read of more than `MAX_READ` bytes (a pax or GNU long-name header of
gigabytes is read whole by `tarfile`); members are regular files and folders only (links,
devices, sparse files are refused), each charged as it is copied. Member names are relative
paths inside the target (no `..`, no absolute or drive paths), and at most `max_members` are
read. Nothing lands outside the target and nothing is written past the budget.
"""

from __future__ import annotations

import bz2
import gzip
import lzma
import tarfile
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import IO, Any, BinaryIO

from memories import zipdir
from memories.inflate import Budget, blocks_of, copy_into, pieces
from memories.validation import InvalidMemory, TooLarge, Violation

TITLE = "Archive not accepted"
#: the largest read `tarfile` may make at once (its member data comes in pieces smaller than this)
MAX_READ = 4 << 20
#: first bytes -> an opener of the decompressed stream, for compressed tars
TAR_LAYERS: dict[bytes, Callable[[BinaryIO], IO[bytes]]] = {
    b"\x1f\x8b": lambda f: gzip.GzipFile(fileobj=f, mode="rb"),
    b"BZh": lambda f: bz2.BZ2File(f, "rb"),
    b"\xfd7zXZ\x00": lambda f: lzma.LZMAFile(f, "rb"),
}
UNREADABLE = (
    tarfile.TarError,
    zipfile.BadZipFile,
    zlib.error,
    OSError,
    EOFError,
    ValueError,
    lzma.LZMAError,
    LookupError,
    OverflowError,
)


class _ReadTooLarge(OSError):
    pass


class _Guarded:
    """A plain file as `tarfile` sees it, refusing reads larger than `MAX_READ`."""

    def __init__(self, f: BinaryIO) -> None:
        self._f = f

    def read(self, size: int = -1) -> bytes:
        if size is None or size < 0 or size > MAX_READ:
            raise _ReadTooLarge(f"a tar header asks for a read of {size} bytes")
        return self._f.read(size)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()


def _refused(name: str, detail: str) -> InvalidMemory:
    return InvalidMemory([Violation("", f"{name}: {detail}; nothing stored")], TITLE)


def member_path(name: str) -> PurePosixPath | None:
    """A member's name as a relative path inside the target (None: it would land elsewhere)."""
    p = PurePosixPath(name.replace("\\", "/"))
    parts = [x for x in p.parts if x not in ("", ".")]
    if p.is_absolute() or not parts or ".." in parts or ":" in parts[0]:
        return None
    return PurePosixPath(*parts)


def unpack(archive: Path, into: Path, budget: Budget, max_members: int, scratch: Path, name: str) -> None:
    """Unpack a zip or a (compressed) tar of a bag folder into `into`, within the bounds."""
    try:
        with archive.open("rb") as f:
            is_zip = zipfile.is_zipfile(f)
        if is_zip:
            _unzip(archive, into, budget, max_members, name)
        else:
            _untar(archive, into, budget, max_members, scratch, name)
    except (InvalidMemory, TooLarge):
        raise
    except UNREADABLE as exc:
        raise _refused(name, f"the archive cannot be read ({type(exc).__name__}: {exc})") from exc


def _target(into: Path, member: str, name: str) -> Path:
    path = member_path(member)
    if path is None:
        raise _refused(name, f"member {member!r} would be written outside the bag folder")
    target = into / path
    target.parent.mkdir(parents=True, exist_ok=True)
    return target


def _unzip(archive: Path, into: Path, budget: Budget, max_members: int, name: str) -> None:
    with archive.open("rb") as f:
        zipdir.check(f, name, max_members)
        with zipfile.ZipFile(f) as z:
            members = z.infolist()
            if len(members) > max_members:
                raise _refused(name, f"{len(members)} members (at most {max_members}, ROBOMEMORY_MAX_ARCHIVE_MEMBERS)")
            budget.check(sum(m.file_size for m in members), f"{name} (its members' declared sizes)")
            for info in members:
                if info.is_dir():
                    continue
                what = f"{name}: member {info.filename!r}"
                if info.flag_bits & 0x1:
                    raise _refused(name, f"member {info.filename!r} is encrypted")
                target = _target(into, info.filename, name)
                with target.open("wb") as dst:
                    if info.compress_type in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                        with z.open(info) as src:  # zipfile bounds each deflate step by the read size
                            copy_into(src, dst, budget, what)
                    elif info.compress_type == zipfile.ZIP_BZIP2:
                        _bunzip_member(f, info, dst, budget, what)
                    else:
                        raise _refused(
                            name,
                            f"member {info.filename!r} uses compression method {info.compress_type}; "
                            "stored, deflate and bzip2 members are read",
                        )


def _bunzip_member(f: BinaryIO, info: zipfile.ZipInfo, dst: BinaryIO, budget: Budget, what: str) -> None:
    """A bzip2 member streamed by piece: zipfile decompresses each read of such a member without
    a bound (one read of compressed zeros may be gigabytes), so its raw bytes are read here, from
    after its local header (APPNOTE 4.3.7), and decompressed through `memories.inflate`."""
    f.seek(info.header_offset)
    local = f.read(30)
    if len(local) != 30 or local[:4] != b"PK\x03\x04":
        raise zipfile.BadZipFile(f"{what}: no local header")
    f.seek(info.header_offset + 30 + int.from_bytes(local[26:28], "little") + int.from_bytes(local[28:30], "little"))
    got = 0
    for piece in pieces("bz2", blocks_of(f, info.compress_size)):
        got += len(piece)
        if got > info.file_size:
            raise zipfile.BadZipFile(f"{what} holds more than the {info.file_size} bytes it declares")
        budget.take(len(piece), what)
        dst.write(piece)


def _plain_tar(archive: Path, budget: Budget, scratch: Path, name: str) -> Path:
    """The archive itself when it is a plain tar, else its decompressed layer in `scratch`."""
    with archive.open("rb") as f:
        head = f.read(8)
    layer = next((open_ for magic, open_ in TAR_LAYERS.items() if head.startswith(magic)), None)
    if layer is None:
        return archive
    plain = scratch / "archive.tar"
    with archive.open("rb") as raw, layer(raw) as src, plain.open("wb") as dst:
        copy_into(src, dst, budget, f"{name} (its compressed layer)")
    return plain


def _untar(archive: Path, into: Path, budget: Budget, max_members: int, scratch: Path, name: str) -> None:
    plain = _plain_tar(archive, budget, scratch, name)
    with plain.open("rb") as f:
        guarded: Any = _Guarded(f)
        try:
            with tarfile.open(fileobj=guarded, mode="r:") as t:
                _untar_members(t, into, budget, max_members, name)
        except _ReadTooLarge as exc:
            raise _refused(name, str(exc)) from exc


def _untar_members(t: tarfile.TarFile, into: Path, budget: Budget, max_members: int, name: str) -> None:
    count = 0
    for member in t:
        count += 1
        if count > max_members:
            raise _refused(name, f"more than {max_members} members (ROBOMEMORY_MAX_ARCHIVE_MEMBERS)")
        if member.isdir():
            if member_path(member.name) is None:
                raise _refused(name, f"member {member.name!r} would be written outside the bag folder")
            continue
        if not member.isreg() or member.issparse():
            kind = "a sparse file" if member.issparse() else "a link" if member.issym() or member.islnk() else "special"
            raise _refused(name, f"member {member.name!r} is {kind}; a bag folder holds regular files only")
        what = f"{name}: member {member.name!r}"
        budget.check(member.size, what)
        target = _target(into, member.name, name)
        src = t.extractfile(member)
        if src is None:
            raise _refused(name, f"member {member.name!r} cannot be read")
        with src, target.open("wb") as dst:
            copy_into(src, dst, budget, what)
