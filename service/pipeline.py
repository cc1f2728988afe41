"""The one place where memories meet parsers: validate -> derive -> store, all or nothing."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any

import numpy as np

import parsers
from memories.importers import UnknownFormat, import_files
from memories.model import Memory
from memories.store.base import MemoryExists, Store
from memories.validation import InvalidMemory, Problem, parse_memory


def ingest(store: Store, memory: Memory, *, replace: bool = False) -> str:
    """Derive and store a validated memory in one atomic write; returns its id."""
    if not replace and store.has_memory(memory.id):
        raise MemoryExists(memory.id)
    derived = parsers.derive(memory)
    store.put_memory(memory, derived, replace=replace)
    return memory.id


def ingest_document(
    store: Store, doc: Any, arrays: Mapping[str, np.ndarray] | None = None, *, replace: bool = False
) -> str:
    return ingest(store, parse_memory(doc, arrays), replace=replace)


def content_id(files: Mapping[str, bytes]) -> str:
    """A stable id for imported content, so importing the same log twice is a conflict, not a copy."""
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + files[name])
    return digest.hexdigest()[:16]


def ingest_import(store: Store, fmt: str, files: Mapping[str, bytes], *, replace: bool = False) -> str:
    try:
        doc, arrays = import_files(fmt, files)
    except (InvalidMemory, UnknownFormat):
        raise
    except Exception as exc:  # noqa: BLE001 - a foreign log that breaks its importer is bad input, not a crash
        raise InvalidMemory(
            [Problem("", f"cannot import as {fmt}: {type(exc).__name__}: {exc}")], "Import failed"
        ) from exc
    header = doc.get("memory")
    if isinstance(header, dict) and not header.get("id"):
        header["id"] = content_id({k: v for k, v in files.items() if v})
    return ingest_document(store, doc, arrays, replace=replace)


def rederive(store: Store, memory_id: str) -> dict[str, int]:
    """Run the parsers again over a stored memory (e.g. after a rule changed)."""
    derived = parsers.derive(store.load_memory(memory_id))
    store.replace_derived(memory_id, derived)
    return {k: len(v) for k, v in derived.items()}
