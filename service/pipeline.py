"""The one way in: decode or import -> validate -> derive -> store, all or nothing.

REST uploads, REST imports, `robomemory load` and `robomemory validate` all come through
here, so a log gets the same id, the same 409 and the same messages whichever way it arrives.
This is also the one place where memories meet parsers.

Writes of one memory are serialised here (`Store.exclusive`) and every read-modify-write
(`update`, `rederive`) names the revision it read, so two geometry appends both survive and an
append racing a DELETE never brings the memory back. A write that lost to another process is
retried a few times; after that its `ConcurrentWrite` is the caller's 409.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

import parsers
from core.model import Memory
from memories.export import to_v1
from memories.importers import Part, Source, as_bytes, clocks, content_id, get_importer, parts, source
from memories.importers.xml_safety import screen_xml
from memories.inflate import Busy
from memories.store.base import Access, ConcurrentWrite, MemoryExists, MemoryNotFound, Store
from memories.validation import InvalidMemory, Limits, Violation, loads, parse_memory

log = logging.getLogger(__name__)
T = TypeVar("T")
#: tries of a write that keeps losing to writers in other processes
WRITE_ATTEMPTS = 3


def retried(write: Callable[[], T], attempts: int = WRITE_ATTEMPTS) -> T:
    """`write()`, again after a `ConcurrentWrite` (another process committed first)."""
    for attempt in range(attempts):
        try:
            return write()
        except ConcurrentWrite:
            if attempt == attempts - 1:
                raise
            log.info("write lost to a concurrent one; trying again")
    raise AssertionError("unreachable")


def _identifying(groups: Mapping[str, Mapping[str, Part]]) -> list[Part]:
    """The parts the content id is computed from: each importer's `identity` of its parts (a
    CRAM log without the metadata.xml that annotates it), empty parts left out."""
    found = [p for kind, group in groups.items() for p in get_importer(kind).identifying(group)]
    return [p for p in found if not isinstance(p, bytes) or p]


def _read(fmt: str, files: Mapping[str, Part], name: str | None, options: Mapping[str, Any], limits: Limits) -> Any:
    """One importer over its parts; a foreign log that breaks it is bad input, not a crash."""
    importer = get_importer(fmt)
    try:
        if not importer.reads_paths:  # XML logs and their metadata: no unsafe DTD gets to a parser
            screen_xml({k: as_bytes(v) for k, v in files.items()}, limits.max_xml_entity_bytes)
        return importer.run(files, name, limits=limits, **options)
    except (InvalidMemory, Busy):
        raise
    except Exception as exc:  # noqa: BLE001 - logged with its traceback, answered as a 422
        log.warning("importer %s failed on %s", fmt, sorted(files), exc_info=True)
        raise InvalidMemory(
            [Violation("", f"cannot import as {fmt}: {type(exc).__name__}: {exc}")], "Import failed"
        ) from exc


def imported(
    fmt: str | None,
    files: Mapping[str, Part],
    name: str | None = None,
    limits: Limits | None = None,
    *,
    time_offset: float | None = None,
    allow_disjoint: bool = False,
    **options: Any,
) -> Memory:
    """A validated memory from foreign files, every part used (or a 422 naming the one no
    importer understood); its id is the content id unless the log has one. `fmt` None: each
    part's importer is found from its name and first bytes. `options` go to the importers that
    declare them (a bag's `topics`, a `progress` callback). The narrative, its poses and its
    declared span must meet in time (`clocks.meet`: `time_offset` seconds are added to the
    poses, `allow_disjoint` stores them apart with a warning)."""
    limits = limits or Limits()
    groups = parts.classify(files, fmt)  # UnknownFormat for an unregistered name
    parts.check_joinable(groups)
    results = {kind: _read(kind, group, name, options, limits) for kind, group in groups.items()}
    if time_offset is not None:
        results = clocks.offset(results, time_offset)
    doc, arrays = clocks.meet(*parts.join(results), allow_disjoint=allow_disjoint, time_offset=time_offset)
    header = doc.get("memory")
    if isinstance(header, dict) and not header.get("id"):
        header["id"] = content_id(_identifying(groups))
    return parse_memory(doc, arrays, limits=limits)


def prepared(src: Source, **options: Any) -> Memory:
    """The validated memory files on disk hold: imported, or decoded as v1 JSON."""
    if src.formats:
        return imported(src.formats[0] if len(src.formats) == 1 else None, src.files, src.name, **options)
    (path,) = src.files.values()
    return parse_memory(loads(path.read_bytes()))


def ingest(store: Store, memory: Memory, *, replace: bool = False, access: Access | None = None) -> str:
    """Derive and store a validated memory in one atomic write; returns its id."""
    with store.exclusive(memory.id):
        if not replace and store.has_memory(memory.id):
            raise MemoryExists(memory.id)
        derived = parsers.derive(memory)
        retried(lambda: store.put_memory(memory, derived, replace=replace, access=access))
    log.info("stored memory %s (%s)", memory.id, ", ".join(f"{k}: {len(v)}" for k, v in derived.items() if v))
    return memory.id


def update(store: Store, memory_id: str, change: Callable[[Memory], Memory]) -> Memory:
    """Read-modify-write: `change` the stored memory, derive and store it, based on the revision
    read (so nothing another write committed meanwhile is lost, and a deleted memory stays
    deleted: `MemoryNotFound`). Returns the memory stored."""

    def attempt() -> Memory:
        revision = store.revision(memory_id)
        if revision is None:
            raise MemoryNotFound(memory_id)
        memory = change(store.load_memory(memory_id))
        derived = parsers.derive(memory)
        store.put_memory(memory, derived, replace=True, expected_revision=revision)
        return memory

    with store.exclusive(memory_id):
        return retried(attempt)


def delete(store: Store, memory_id: str) -> bool:
    """Remove a memory (after any write of it in progress here); False when there was none."""
    with store.exclusive(memory_id):
        return retried(lambda: store.delete_memory(memory_id))


def ingest_document(
    store: Store,
    doc: Any,
    arrays: Mapping[str, np.ndarray] | None = None,
    *,
    replace: bool = False,
    access: Access | None = None,
    limits: Limits | None = None,
) -> str:
    return ingest(store, parse_memory(doc, arrays, limits=limits), replace=replace, access=access)


def _refuse_stored(store: Store, fmt: str | None, files: Mapping[str, Part]) -> None:
    """A re-import costs a hash, not a parse (an importer that names its own id, e.g. from the
    storage files inside an archive, is still refused by `ingest`)."""
    memory_id = content_id(_identifying(parts.classify(files, fmt)))
    if store.has_memory(memory_id):
        raise MemoryExists(memory_id)


def ingest_import(
    store: Store,
    fmt: str | None,
    files: Mapping[str, Part],
    *,
    name: str | None = None,
    replace: bool = False,
    access: Access | None = None,
    limits: Limits | None = None,
    **options: Any,
) -> str:
    """Import foreign files as one memory (REST's `POST /memories/import`)."""
    if not replace:
        _refuse_stored(store, fmt, files)
    return ingest(store, imported(fmt, files, name, limits, **options), replace=replace, access=access)


def ingest_source(store: Store, src: Source, *, replace: bool = False, **options: Any) -> str:
    """`robomemory load`: files on disk (one path, or an OWL log with its tf) as one memory."""
    if src.formats and not replace:
        _refuse_stored(store, src.formats[0] if len(src.formats) == 1 else None, src.files)
    return ingest(store, prepared(src, **options), replace=replace)


def ingest_path(store: Store, path: str | Path, *, replace: bool = False, **options: Any) -> str:
    """`robomemory load PATH`: a v1 JSON file, a log file, a bag, or a directory of dump or bag files."""
    return ingest_source(store, source(path), replace=replace, **options)


def check_path(path: str | Path, **options: Any) -> Memory:
    """`robomemory validate PATH`: the memory `ingest_path` would store, without storing it."""
    return prepared(source(path), **options)


def ingest_geometry(
    store: Store,
    memory_id: str,
    geometry: list[Any],
    contacts: list[Any] | None,
    arrays: Mapping[str, np.ndarray],
    *,
    replace: bool = False,
) -> Memory:
    """A stored memory with more (or, with `replace`, other) geometry tracks and contacts,
    validated as one v1 document and re-derived in one atomic write; the memory stored.

    The uploaded entries go first while validating so that problems point into the request
    body (`/geometry/0/aabb_min/3`); the stored order is the current entries, then the new.
    Contacts are replaced only when `replace` and the upload has some.
    """

    def merged(current: Memory) -> Memory:
        doc = to_v1(current)
        keep_geometry = [] if replace else doc["geometry"]
        keep_contacts = doc["contacts"] if contacts is None or not replace else []
        new_contacts = contacts or []
        doc["geometry"] = [*geometry, *keep_geometry]
        doc["contacts"] = [*new_contacts, *keep_contacts]
        memory = parse_memory(doc, arrays)
        n_g, n_c = len(geometry), len(new_contacts)
        memory.geometry = memory.geometry[n_g:] + memory.geometry[:n_g]
        contacts_now = memory.doc.get("contacts") or []
        memory.doc["contacts"] = contacts_now[n_c:] + contacts_now[:n_c]
        return memory

    # serialised with the memory's other writes and based on the revision read: two appends
    # both survive, and an append racing a DELETE never brings the memory back
    return update(store, memory_id, merged)


def rederive(store: Store, memory_id: str) -> dict[str, int]:
    """Run the parsers again over a stored memory (e.g. after a rule changed)."""

    def attempt() -> dict[str, list[dict]]:
        revision = store.revision(memory_id)
        if revision is None:
            raise MemoryNotFound(memory_id)
        derived = parsers.derive(store.load_memory(memory_id))
        store.replace_derived(memory_id, derived, expected_revision=revision)
        return derived

    with store.exclusive(memory_id):
        derived = retried(attempt)
    return {k: len(v) for k, v in derived.items()}
