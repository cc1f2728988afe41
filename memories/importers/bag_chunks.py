"""Every compressed chunk of a bag, checked against the upload's byte budget before `rosbags` reads it.

`rosbags` decompresses a chunk whole and in memory (`bz2.decompress`, `lz4.frame.decompress`,
`zstd.decompress`) and compares sizes afterwards, so one 27 KB bz2 chunk can take gigabytes
before anything is refused. Here each chunk the reader will open is found the way the reader
finds it — ROS 1: the chunk positions of the bag's chunk-info records (ROS bag 2.0 format);
MCAP: the chunk-index records of the summary and the chunk records of the data section (MCAP
spec) — and streamed through `memories.inflate` piece by piece: its output is charged to the
budget and may not pass `most_per_chunk` nor the size the chunk declares. Only then does the
reader run, on chunks known to fit. ROS 2 folders: each storage file; a folder under per-file
zstd (`compression_mode: file`) is unpacked here, charged as it is written, into a scratch
folder the reader then reads as an uncompressed bag (so the reader makes no unbounded, unnamed
copy of its own); per-message zstd is checked per message (`.db3`).
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from memories.inflate import Budget, UnknownCodec, blocks_of, drain, pieces
from memories.validation import InvalidMemory, TooLarge, Violation

TITLE = "Invalid ROS bag"
#: ROS 1 chunk `compression` values -> codec names of `memories.inflate`
ROS1_CODECS = {"none": None, "bz2": "bz2", "lz4": "lz4"}
#: MCAP chunk `compression` values -> codec names
MCAP_CODECS = {"": None, "lz4": "lz4", "zstd": "zstd"}
#: a ROS 1 record header (connection headers carry message definitions) may be this large
MAX_HEADER = 16 << 20
ROS1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"


class Damaged(ValueError):
    """The bag's structure is not what its format says (a 422: the reader would fail too)."""


@dataclass(frozen=True)
class Bounds:
    budget: Budget
    most_per_chunk: int
    setting: str = "ROBOMEMORY_MAX_CHUNK_BYTES"


@contextmanager
def checked(paths: Sequence[Path], bounds: Bounds, *, scan: bool = True) -> Iterator[list[Path]]:
    """The bag paths to open (`rosbag.read_bag`'s `paths`), every storage file checked (`scan`):
    the same paths, or for a folder under per-file zstd its unpacked copy (removed afterwards)."""
    with ExitStack() as stack:
        out = []
        for path in paths:
            if path.is_dir():
                out.append(_check_folder(path, bounds, stack, scan))
            else:
                if scan:
                    check_file(path, bounds)
                out.append(path)
        yield out


def check_file(path: Path, bounds: Bounds) -> None:
    with path.open("rb") as f:
        head = f.read(len(ROS1_MAGIC))
        f.seek(0)
        try:
            if head.startswith(ROS1_MAGIC):
                _check_ros1(f, path.name, bounds)
            elif head.startswith(MCAP_MAGIC):
                _check_mcap(f, path.name, bounds)
        except (
            Damaged,
            struct.error,
            UnknownCodec,
            OSError,
            EOFError,
            ValueError,
            RuntimeError,
            LookupError,
            OverflowError,
        ) as exc:
            if isinstance(exc, InvalidMemory):
                raise
            raise InvalidMemory(
                [Violation("", f"{path.name}: the bag cannot be read ({exc}); it may be corrupt; nothing stored")],
                TITLE,
            ) from exc


def _chunk(
    f: BinaryIO,
    codec_name: str,
    codecs: dict[str, str | None],
    size: int,
    declared: int | None,
    what: str,
    bounds: Bounds,
) -> int:
    """One chunk of `size` compressed bytes at the file's position, `declared` bytes decompressed:
    the bytes it holds decompressed."""
    if codec_name not in codecs:
        raise Damaged(f"{what}: compression {codec_name!r} is not supported")
    codec = codecs[codec_name]
    most = bounds.most_per_chunk if declared is None else min(bounds.most_per_chunk, declared)
    if declared is not None and declared > bounds.most_per_chunk:
        raise _chunk_too_large(what, declared, bounds)
    if codec is None:  # stored: nothing expands, but the reader holds `size` bytes of it at once
        if size > bounds.most_per_chunk:
            raise _chunk_too_large(what, size, bounds)
        return size
    try:
        got = drain(codec, blocks_of(f, size), bounds.budget, what, most=bounds.most_per_chunk)
    except TooLarge:
        raise
    except Exception as exc:  # noqa: BLE001 - every codec error of a damaged chunk
        raise Damaged(f"{what}: {codec_name} data is damaged ({type(exc).__name__}: {exc})") from exc
    if got > most:
        raise Damaged(f"{what} decompresses to {got} bytes, more than the {most} it declares")
    return got if codec is not None else size


def _chunk_too_large(what: str, size: int, bounds: Bounds) -> TooLarge:
    detail = (
        f"{what} holds {size} bytes decompressed; one chunk may hold {bounds.most_per_chunk} "
        f"({bounds.setting}); nothing stored"
    )
    return TooLarge([Violation("", detail)], "Bag chunk too large")


# --------------------------------------------------------------------------- ROS 1


def _u32(f: BinaryIO) -> int:
    data = f.read(4)
    if len(data) != 4:
        raise Damaged("the file ends inside a record")
    return int.from_bytes(data, "little")


def _ros1_header(f: BinaryIO) -> dict[str, bytes]:
    size = _u32(f)
    if size > MAX_HEADER:
        raise Damaged(f"a record header of {size} bytes")
    data = f.read(size)
    if len(data) != size:
        raise Damaged("the file ends inside a record header")
    fields: dict[str, bytes] = {}
    pos = 0
    while pos < size:
        n = int.from_bytes(data[pos : pos + 4], "little")
        pos += 4
        name, sep, value = data[pos : pos + n].partition(b"=")
        if not sep or pos + n > size:
            raise Damaged("a record header field cannot be parsed")
        fields[name.decode("latin-1")] = value
        pos += n
    return fields


def _uint(fields: dict[str, bytes], name: str) -> int:
    value = fields.get(name)
    if value is None:
        raise Damaged(f"a record lacks its {name!r} field")
    return int.from_bytes(value, "little")


def _check_ros1(f: BinaryIO, name: str, bounds: Bounds) -> None:
    """The chunks the reader opens: those the chunk-info records of the index name; then what
    re-reading them costs (`_rereads`)."""
    f.readline()
    bag = _ros1_header(f)
    index_pos, conn_count, chunk_count = _uint(bag, "index_pos"), _uint(bag, "conn_count"), _uint(bag, "chunk_count")
    if index_pos == 0 or chunk_count == 0:
        return  # not indexed (the reader refuses it) or empty
    f.seek(index_pos)
    for _ in range(conn_count):
        _ros1_header(f)
        f.seek(_u32(f), 1)
    chunks = []
    for _ in range(chunk_count):
        info = _ros1_header(f)
        count = _uint(info, "count")
        chunks.append((_uint(info, "chunk_pos"), count))
        f.seek(4 + 8 * count, 1)
    sizes, ends = [], []
    for k, (pos, _) in enumerate(chunks):
        f.seek(pos)
        chunk = _ros1_header(f)
        size = _u32(f)
        data_at = f.tell()
        compression = chunk.get("compression", b"").decode("latin-1")
        declared = _uint(chunk, "size") if "size" in chunk else None
        sizes.append(_chunk(f, compression, ROS1_CODECS, size, declared, f"{name}: chunk {k} ({compression})", bounds))
        ends.append(data_at + size)
    _rereads(f, name, chunks, ends, sizes, bounds)


#: one index entry of a ROS 1 chunk: time (sec, nsec) and the message's offset in the chunk
INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])


def _index_times(f: BinaryIO, end: int, connections: int) -> Iterator[np.ndarray]:
    """The message times (ns) of each index-data record after a chunk's data (one per connection)."""
    f.seek(end)
    for _ in range(connections):
        _ros1_header(f)
        size = _u32(f)
        data = f.read(size - size % INDEX_ENTRY.itemsize)
        f.seek(size % INDEX_ENTRY.itemsize, 1)
        entries = np.frombuffer(data, dtype=INDEX_ENTRY)
        yield entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"]


def _rereads(f: BinaryIO, name: str, chunks: list, ends: list[int], sizes: list[int], bounds: Bounds) -> None:
    """The reader visits messages in time order and decompresses a chunk again each time the
    next message lies in another one: chunks whose message times interleave are decompressed over
    and over (a CPU bomb of a few chunks). Their times (the index after each chunk) give that
    order; each re-read is charged to the budget. Chunks in time order cost nothing more (the
    usual case: checked from each chunk's first and last time, no list of messages kept)."""
    spans = []
    for (_, connections), end in zip(chunks, ends, strict=True):
        times = [t for t in _index_times(f, end, connections) if len(t)]
        if times:
            spans.append((min(int(t.min()) for t in times), max(int(t.max()) for t in times)))
        else:
            spans.append(None)
    ordered = sorted((s, k) for k, s in enumerate(spans) if s is not None)
    if all(a[0][1] < b[0][0] for a, b in zip(ordered, ordered[1:], strict=False)):
        return
    at, chunk_of = [], []
    for k, ((_, connections), end) in enumerate(zip(chunks, ends, strict=True)):
        for times in _index_times(f, end, connections):
            at.append(times)
            chunk_of.append(np.full(len(times), k, dtype=np.int32))
    times, owner = np.concatenate(at), np.concatenate(chunk_of)
    position = np.asarray([pos for pos, _ in chunks], dtype=np.int64)[owner]
    order = np.lexsort((position, times))  # the reader's merge: by time, then chunk position
    visited = owner[order]
    starts = visited[np.r_[True, visited[1:] != visited[:-1]]]
    extra = int(np.asarray(sizes, dtype=np.int64)[starts].sum()) - sum(sizes[k] for k in set(starts.tolist()))
    if extra > 0:
        bounds.budget.take(extra, f"{name}: chunks read {len(starts)} times over (their message times interleave)")


# --------------------------------------------------------------------------- MCAP


def _u64(data: bytes, at: int) -> int:
    return int.from_bytes(data[at : at + 8], "little")


def _records(f: BinaryIO, start: int, end: int) -> Iterator[tuple[int, int, int]]:
    """(opcode, body offset, body length) of the top-level records in [start, end)."""
    f.seek(start)
    pos = start
    while pos < end:
        head = f.read(9)
        if len(head) != 9:
            raise Damaged("the file ends inside a record")
        op, length = head[0], _u64(head, 1)
        yield op, pos + 9, length
        pos += 9 + length
        f.seek(pos)


def _string(data: bytes, at: int) -> tuple[str, int]:
    n = int.from_bytes(data[at : at + 4], "little")
    return data[at + 4 : at + 4 + n].decode("utf-8", "replace"), at + 4 + n


def _check_mcap(f: BinaryIO, name: str, bounds: Bounds) -> None:
    """Chunks as the reader finds them: the summary's chunk indexes (where the reader seeks) and
    the data section's chunk records (the scans it falls back on)."""
    f.seek(0, 2)
    size = f.tell()
    if size < 8 + 9 + 37:
        raise Damaged("too short for an MCAP file")
    f.seek(8)
    op, start, length = next(_records(f, 8, 9))
    if op != 0x01:
        raise Damaged("no header record")
    data_start = start + length
    f.seek(size - 37)
    footer = f.read(37)
    summary_start = _u64(footer, 9)
    footer_start = size - 37
    data_end = summary_start if summary_start and data_start <= summary_start <= footer_start else footer_start
    chunks = 0
    for op, at, length in _records(f, data_start, data_end):
        if op != 0x06:
            continue
        f.seek(at)
        fixed = f.read(28)
        declared = _u64(fixed, 16)
        comp_len = int.from_bytes(f.read(4), "little")
        compression = f.read(comp_len).decode("utf-8", "replace")
        compressed = int.from_bytes(f.read(8), "little")
        if 28 + 4 + comp_len + 8 + compressed > length:
            raise Damaged("compressed data exceeds its chunk record boundary")
        _chunk(
            f,
            compression,
            MCAP_CODECS,
            compressed,
            declared,
            f"{name}: chunk {chunks} ({compression or 'none'})",
            bounds,
        )
        chunks += 1
    if not summary_start or data_end != summary_start:
        return
    k = 0
    f.seek(summary_start)
    while True:
        op_byte = f.read(1)
        if not op_byte or op_byte[0] in (0x02, 0x0E):
            return
        length = int.from_bytes(f.read(8), "little")
        body_at = f.tell()
        if op_byte[0] == 0x08:
            if length > MAX_HEADER:
                raise Damaged("a chunk index record is too large")
            rec = f.read(length)
            offset = _u64(rec, 16)
            n = int.from_bytes(rec[32:36], "little")
            compression, at = _string(rec, 36 + n + 8)
            compressed, declared = _u64(rec, at), _u64(rec, at + 8)
            f.seek(offset + 9 + 40 + len(compression))
            what = f"{name}: indexed chunk {k} ({compression or 'none'})"
            _chunk(f, compression, MCAP_CODECS, compressed, declared, what, bounds)
            k += 1
        f.seek(body_at + length)


# --------------------------------------------------------------------------- ROS 2 folders


def _metadata(folder: Path) -> dict:
    from ruamel.yaml import YAML

    try:
        doc = YAML(typ="safe").load((folder / "metadata.yaml").read_text())
        info = doc["rosbag2_bagfile_information"]
    except Exception:  # noqa: BLE001 - the reader says what is wrong with the metadata
        return {}
    return info if isinstance(info, dict) else {}


def _check_folder(folder: Path, bounds: Bounds, stack: ExitStack, scan: bool) -> Path:
    """A ROS 2 folder: its storage files checked; under per-file zstd, unpacked (within the budget)
    into a scratch folder with the metadata saying so, which is what gets read."""
    info = _metadata(folder) if (folder / "metadata.yaml").exists() else {}
    mode = str(info.get("compression_mode") or "").lower()
    if mode == "file":
        return _unpacked(folder, info, bounds, stack)
    if not scan:
        return folder
    files = [folder / Path(str(p)).name for p in info.get("relative_file_paths") or []]
    files = [p for p in files if p.is_file()] or sorted(p for p in folder.iterdir() if p.is_file())
    for path in files:
        if mode == "message" and path.suffix == ".db3":
            _check_db3_messages(path, bounds)
        elif mode == "message":
            raise InvalidMemory(
                [
                    Violation(
                        "",
                        f"{path.name}: per-message compression is read from .db3 storage only; "
                        "recompress the bag with MCAP chunk compression (ros2 bag convert)",
                    )
                ],
                TITLE,
            )
        else:
            check_file(path, bounds)
    return folder


def _unpacked(folder: Path, info: dict, bounds: Bounds, stack: ExitStack) -> Path:
    """A folder under per-file zstd as an uncompressed folder in scratch, each file charged as it
    is written and then checked as storage; its metadata names the unpacked files, no compression."""
    from ruamel.yaml import YAML

    from memories.scratch import scratch_dir

    target = Path(stack.enter_context(scratch_dir("bag"))) / folder.name
    target.mkdir()
    names = [Path(str(p)).name for p in info.get("relative_file_paths") or []]
    for name in names:
        source = folder / name
        if not source.is_file():
            continue  # the reader says which file is missing
        inner = target / Path(name).stem
        _unzstd(source, inner, bounds)
        check_file(inner, bounds)
    yaml = YAML(typ="safe")
    doc = yaml.load((folder / "metadata.yaml").read_text())
    meta = doc["rosbag2_bagfile_information"]
    meta["relative_file_paths"] = [Path(n).stem for n in names]
    meta["compression_mode"] = ""
    meta["compression_format"] = ""
    for entry in meta.get("files") or []:
        if isinstance(entry, dict) and "path" in entry:
            entry["path"] = Path(str(entry["path"])).stem
    with (target / "metadata.yaml").open("w") as out:
        yaml.dump(doc, out)
    return target


def _unzstd(path: Path, inner: Path, bounds: Bounds) -> None:
    with path.open("rb") as src, inner.open("wb") as out:
        try:
            for piece in pieces("zstd", blocks_of(src)):
                bounds.budget.take(len(piece), f"{path.name} (zstd)")
                out.write(piece)
        except TooLarge:
            raise
        except Exception as exc:  # noqa: BLE001 - a damaged zstd layer
            raise InvalidMemory(
                [Violation("", f"{path.name}: its zstd layer is damaged ({exc}); nothing stored")], TITLE
            ) from exc


def _check_db3_messages(path: Path, bounds: Bounds) -> None:
    """Per-message zstd in SQLite storage: each message streamed against the bounds."""
    try:
        with closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
            for k, (data,) in enumerate(db.execute("SELECT data FROM messages")):
                what = f"{path.name}: message {k} (zstd)"
                try:
                    drain("zstd", [bytes(data)], bounds.budget, what, most=bounds.most_per_chunk)
                except TooLarge:
                    raise
                except Exception as exc:  # noqa: BLE001 - damaged message data
                    raise InvalidMemory([Violation("", f"{what} is damaged ({exc}); nothing stored")], TITLE) from exc
    except sqlite3.Error:
        return  # not readable as SQLite: the reader says so
