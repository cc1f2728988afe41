"""Importers: the registry of foreign formats -> v1 documents.

An importer declares its `name` (the `?format=` of `POST /memories/import`), `accepts(name,
head)` — whether a file, by its name or path and its first `HEAD_BYTES` bytes, is one it
reads — and `read(files, name=None, **options)`: the files (name -> bytes, or name -> path on
disk for an importer that `reads_paths`) to a v1 document plus any big arrays in `.npz` naming
(`<prefix>/t`, `<prefix>/position`, …, referenced by `"npz": prefix`), so imported data passes
the same validation as a v1 upload. `name` names the memory when the files do not; `options`
are the ones the importer declares (a bag's extra `topics`, a `progress` callback).

`source(path)` is how a path on disk becomes files for an importer (the CLI's way in): a file
goes to the importer that accepts it, with the files its `beside` adds from its directory (a
CRAM log's `metadata.xml`); a directory contributes the files below it that one importer
accepts (a mongodump's `tf.bson`, `triples.bson`, …; a ROS 2 bag folder's `metadata.yaml` and
storage files). A file no importer accepts is a v1 JSON document. Files stay on disk until an
importer reads them, so a bag of gigabytes is never held in memory. A per-file importer (`per_file`,
MANIAC graphs) reads one file per memory: `expand(path)` turns a directory of such files (a tree
of demonstrations) into the files, and such a file reaches its importer under its last three
path parts (`CHOPPING_SECs/Chopping_01/GraphML.xml`), which name the memory.

Register a format by adding one line to `IMPORTERS`; modules load on first use, so a heavy
importer costs nothing until then. Which importer reads which part of a multi-file import,
and how a narrative joins its poses, is `memories.importers.parts`.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from memories.scratch import scratch_dir
from memories.validation import InvalidMemory, Violation

Imported = tuple[dict[str, Any], dict[str, np.ndarray]]
#: an uploaded or loaded file: its bytes, or the file on disk (large inputs stay there)
Part = bytes | Path
#: how many leading bytes of a file `accepts` sees
HEAD_BYTES = 4096


@dataclass(frozen=True)
class Importer:
    name: str
    #: (file name or path, its first bytes) -> whether this importer reads such a file
    accepts: Callable[[str, bytes], bool]
    #: (files, memory name or None, **options) -> (v1 document, arrays)
    read: Callable[..., Imported]
    #: a file on disk -> the files it is read with from beside it (a CRAM log's metadata.xml)
    beside: Callable[[Path], dict[str, Path]] | None = None
    #: the files that identify the recording, for its content id (None: all of them); a CRAM
    #: log's metadata.xml only annotates the log, so the log has one id with or without it (parts
    #: come as given, bytes or files on disk: a bag is not read into memory to be named)
    identity: Callable[[Mapping[str, Part]], Mapping[str, Part]] | None = None
    #: a file on disk -> the recording's name from where it lies (None: the importer's default);
    #: a mongodump file is named for its dump's folder, not "tf"
    named: Callable[[Path], str | None] | None = None
    #: `read` takes files on disk (name -> Path) and streams them; else name -> bytes
    reads_paths: bool = False
    #: the keyword options `read` takes; other options of an import are not its concern
    options: frozenset[str] = frozenset()
    #: a narrative (actions, objects) or a pose source (frames over time): an import may join
    #: one of each into one memory, as openEASE pairs a CRAM log with its tf
    role: str = "narrative"
    #: each accepted file is a memory of its own (a directory of them is many memories, and
    #: the importer sees the file's last path parts, which name it), not one file of a dump
    per_file: bool = False

    def run(self, files: Mapping[str, Part], name: str | None = None, **options: Any) -> Imported:
        """`read` with the files as it takes them and only the options it declares."""
        mine = {k: v for k, v in options.items() if k in self.options and v is not None}
        if not self.reads_paths:
            return self.read({k: as_bytes(v) for k, v in files.items()}, name, **mine)
        if all(isinstance(v, Path) for v in files.values()):
            return self.read(dict(files), name, **mine)
        with scratch_dir("parts") as tmp:
            return self.read(spooled(files, Path(tmp)), name, **mine)

    def identifying(self, files: Mapping[str, Part]) -> list[Part]:
        """The parts the content id is computed from (`identity`'s choice, else all of them)."""
        if self.identity is None:
            return list(files.values())
        return list(self.identity(files).values())


#: format name -> "module:attribute" of its `Importer`. The order decides which importer
#: claims a file more than one accepts (first wins).
IMPORTERS: dict[str, str] = {
    # before knowrob-owl, which takes any .xml by its suffix: a <GraphML> root is MANIAC's
    "maniac-graphml": "memories.importers.maniac_graphml:IMPORTER",
    "rosbag": "memories.importers.rosbag:IMPORTER",
    "knowrob-mongodump": "memories.importers.knowrob_mongodump:IMPORTER",
    "knowrob-owl": "memories.importers.knowrob_owl:IMPORTER",
}


class UnknownFormat(KeyError):
    pass


@cache
def get_importer(fmt: str) -> Importer:
    try:
        target = IMPORTERS[fmt]
    except KeyError:
        raise UnknownFormat(fmt) from None
    module, attribute = target.split(":")
    return getattr(importlib.import_module(module), attribute)


def import_files(fmt: str, files: Mapping[str, Part], name: str | None = None, **options: Any) -> Imported:
    return get_importer(fmt).run(files, name, **options)


def detect(name: str, head: bytes) -> Importer | None:
    """The first registered importer that accepts a file (None: no importer does)."""
    return next((imp for imp in map(get_importer, IMPORTERS) if imp.accepts(name, head)), None)


# --------------------------------------------------------------------------- parts


def head(part: Part) -> bytes:
    """The first `HEAD_BYTES` of a part, what `accepts` sees."""
    if isinstance(part, Path):
        with part.open("rb") as f:
            return f.read(HEAD_BYTES)
    return bytes(part[:HEAD_BYTES])


def as_bytes(part: Part) -> bytes:
    return part.read_bytes() if isinstance(part, Path) else bytes(part)


def spooled(files: Mapping[str, Part], tmp: Path) -> dict[str, Path]:
    """The parts as files on disk (parts given as bytes are written below `tmp`)."""
    out: dict[str, Path] = {}
    for i, (k, v) in enumerate(files.items()):
        if isinstance(v, Path):
            out[k] = v
        else:
            out[k] = tmp / f"part{i}"
            out[k].write_bytes(v)
    return out


def digest(part: Part) -> str:
    """sha256 of one part, read in chunks when it is a file (bags can be gigabytes)."""
    h = hashlib.sha256()
    if isinstance(part, Path):
        with part.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    else:
        h.update(part)
    return h.hexdigest()


def content_id(parts: Iterable[Part]) -> str:
    """The id of imported content, so importing the same log twice is a conflict, not a copy.
    It depends on the bytes only: the same files sent under other names (a raw body, a
    multipart part, a file on disk) are the same memory. One part: its sha256 (as `sha256sum`
    prints it) cut to 16 hex digits; several: the sha256 of their sorted distinct digests."""
    digests = sorted({digest(p) for p in parts})
    if len(digests) == 1:
        return digests[0][:16]
    return hashlib.sha256("\n".join(digests).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- files on disk


@dataclass(frozen=True)
class Source:
    """Files on disk, with the importers that read them: none (a v1 JSON document), one, or a
    narrative and a pose source that make one memory together."""

    formats: tuple[str, ...]
    files: dict[str, Path]
    name: str | None = None

    @property
    def importer(self) -> Importer | None:
        """The one importer of these files (None: a v1 document, or a joined pair)."""
        return get_importer(self.formats[0]) if len(self.formats) == 1 else None

    def read(self, **options: Any) -> Imported:
        assert self.importer is not None, "a v1 document is decoded, and a pair is joined, not read by one importer"
        return self.importer.run(self.files, self.name, **options)


def source(path: str | Path) -> Source:
    """The files at `path` and their importer. Keys are file names, or paths relative to a
    directory: the names a REST upload of the same files would carry."""
    path = Path(path)
    if not path.is_dir():
        imp = detect(path.name, head(path))
        companions = imp.beside(path) if imp is not None and imp.beside is not None else {}
        name = imp.named(path) if imp is not None and imp.named is not None else None
        key = "/".join(path.resolve().parts[-3:]) if imp is not None and imp.per_file else path.name
        return Source((imp.name,) if imp else (), {key: path, **companions}, name)
    found: dict[str, list[Path]] = {}
    for file in sorted(p for p in path.rglob("*") if p.is_file()):
        imp = detect(file.relative_to(path).as_posix(), head(file))
        if imp is not None:
            found.setdefault(imp.name, []).append(file)
    if len(found) != 1:
        what = f"files of several formats ({', '.join(sorted(found))})" if found else "no file any importer reads"
        raise InvalidMemory(
            [Violation("", f"{what} below {path} (formats: {', '.join(IMPORTERS)})")], "Nothing to import"
        )
    ((fmt, files),) = found.items()
    return Source((fmt,), {f.relative_to(path).as_posix(): f for f in files}, path.resolve().name)


def pair(sources: list[Source]) -> Source | None:
    """Two sources that make one memory together: a narrative given with one pose source (a
    CRAM log and its `tf.bson` or bag, openEASE's pairing). None: they are separate memories."""
    if len(sources) != 2 or any(len(s.formats) != 1 for s in sources):
        return None
    narrative, poses = sorted(sources, key=lambda s: get_importer(s.formats[0]).role)
    roles = (get_importer(narrative.formats[0]).role, get_importer(poses.formats[0]).role)
    if roles != ("narrative", "poses") or set(narrative.files) & set(poses.files):
        return None
    return Source(narrative.formats + poses.formats, {**narrative.files, **poses.files}, narrative.name)


def expand(path: str | Path) -> list[Path]:
    """The paths that are one memory each: a directory holding files a per-file importer
    accepts (a tree of MANIAC demonstrations) stands for those files, in order; anything else
    (a file, a mongodump directory) for itself."""
    path = Path(path)
    if not path.is_dir():
        return [path]
    found = []
    for file in sorted(p for p in path.rglob("*") if p.is_file()):
        importer = detect(file.relative_to(path).as_posix(), head(file))
        if importer is not None and importer.per_file:
            found.append(file)
    return found or [path]
