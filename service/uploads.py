"""Reading upload bodies: JSON, or multipart with a JSON part and `.npz` array parts."""

from __future__ import annotations

import io
import zipfile
from typing import Any

import numpy as np
from fastapi import Request

from memories.validation import InvalidMemory, Problem, loads


def _npz(data: bytes, name: str) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise InvalidMemory(
            [Problem("", f"part {name!r} is not a readable .npz archive: {exc}")], "Invalid array part"
        ) from exc


async def multipart_files(request: Request) -> dict[str, bytes]:
    """All parts of a multipart body as name/filename -> bytes."""
    form = await request.form(max_part_size=256 * 1024 * 1024)
    files: dict[str, bytes] = {}
    for key, value in form.multi_items():
        if hasattr(value, "read"):
            files[value.filename or key] = await value.read()
            files.setdefault(key, files[value.filename or key])
        else:
            files[key] = value.encode()
    return files


async def read_memory_upload(request: Request) -> tuple[Any, dict[str, np.ndarray]]:
    """(decoded v1 document, arrays) from a JSON or multipart upload."""
    ctype = request.headers.get("content-type", "")
    if ctype.startswith("multipart/form-data"):
        form = await request.form(max_part_size=256 * 1024 * 1024)
        doc_bytes: bytes | None = None
        arrays: dict[str, np.ndarray] = {}
        for key, value in form.multi_items():
            data = await value.read() if hasattr(value, "read") else value.encode()
            fname = getattr(value, "filename", None) or ""
            if fname.endswith(".npz") or key.endswith(".npz") or key in ("arrays", "npz"):
                arrays.update(_npz(data, fname or key))
            elif key == "memory" or fname.endswith(".json"):
                doc_bytes = data
        if doc_bytes is None:
            raise InvalidMemory(
                [Problem("", "multipart upload needs a `memory` part holding the v1 JSON")], "Missing memory part"
            )
        return loads(doc_bytes), arrays
    return loads(await request.body()), {}
