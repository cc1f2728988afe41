"""A zip's central directory, bounded before `zipfile` parses it.

`zipfile.ZipFile(f)` reads the whole central directory into `ZipInfo` objects before anyone
can count them: a 94 MB directory of 2 M entries costs 600 MB and seconds of CPU. The end
record (APPNOTE 4.3.16, and its ZIP64 form 4.3.14) states how many entries there are and how
many bytes the directory takes, so both are checked first, from the last 64 KiB of the file.
Every end-record signature there is checked, not just the one a given Python picks (a comment
may hold a decoy), so no version of `zipfile` reads a directory these bounds did not admit.
"""

from __future__ import annotations

import struct
from typing import BinaryIO

from memories.validation import InvalidMemory, Violation

END = b"PK\x05\x06"
END64 = b"PK\x06\x06"
LOCATOR64 = b"PK\x06\x07"
END_SIZE, LOCATOR_SIZE, END64_SIZE = 22, 20, 56
#: directory bytes allowed per admitted member (46 fixed bytes, the name, extra fields, comment)
BYTES_PER_MEMBER = 512
TITLE = "Archive not accepted"


def _end64(f: BinaryIO, at: int) -> tuple[int, int] | None:
    """(entries, directory bytes) of the ZIP64 end record before an end record at `at`."""
    if at < LOCATOR_SIZE + END64_SIZE:
        return None
    f.seek(at - LOCATOR_SIZE)
    if f.read(4) != LOCATOR64:
        return None
    f.seek(at - LOCATOR_SIZE - END64_SIZE)
    data = f.read(END64_SIZE)
    if len(data) != END64_SIZE or data[:4] != END64:
        return None
    _, _, _, _, _, _, _, total, size, _ = struct.unpack("<4sQ2H2L4Q", data)
    return total, size


def directory(f: BinaryIO) -> list[tuple[int, int]]:
    """(entries, directory bytes) of every end record the file's tail holds (ZIP64 ones included)."""
    f.seek(0, 2)
    size = f.tell()
    start = max(size - (1 << 16) - END_SIZE, 0)
    f.seek(start)
    tail = f.read()
    found = []
    at = tail.rfind(END)
    while at >= 0:
        record = tail[at : at + END_SIZE]
        if len(record) == END_SIZE:
            _, _, _, _, total, dir_size, _, _ = struct.unpack("<4s4H2LH", record)
            found.append((total, dir_size))
            wide = _end64(f, start + at)
            if wide is not None:
                found.append(wide)
        at = tail.rfind(END, 0, at)
    return found


def check(f: BinaryIO, name: str, max_members: int) -> None:
    """A 422 before `zipfile` runs when the directory says more than `max_members` entries, or
    takes more than `BYTES_PER_MEMBER` bytes per admitted entry."""
    most = max_members * BYTES_PER_MEMBER
    for total, dir_size in directory(f):
        if total > max_members:
            raise _refused(name, f"its directory lists {total} members (at most {max_members})")
        if dir_size > most:
            raise _refused(name, f"its directory takes {dir_size} bytes (at most {most} for {max_members} members)")
    f.seek(0)


def _refused(name: str, detail: str) -> InvalidMemory:
    return InvalidMemory([Violation("", f"{name}: {detail}; nothing read")], TITLE)
