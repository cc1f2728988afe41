"""Reading upload bodies: JSON, or multipart with a JSON part and `.npz` array parts.

Every bound comes from the settings: a JSON document may be `max_json` bytes (decoded JSON costs
many times its size in memory; big arrays belong in `.npz` parts), a part `max_part`, and all
`.npz` parts of one upload may decompress to `max_npz_bytes` together, and to no more than
`max_decompression_ratio` times their size plus `decompression_allowance`, checked before
anything is decompressed (`memories.npz`); the bytes they declare are reserved in the
process-wide budget (`service.inflight`) until the request is answered.
"""

from __future__ import annotations

import shutil
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from fastapi import Request
from starlette.concurrency import run_in_threadpool

from memories import npz
from memories.inflate import Budget, Busy
from memories.scratch import scratch_dir
from memories.validation import InvalidMemory, Limits, TooLarge, Violation, loads
from service.config import Settings
from service.inflight import InFlight
from service.problems import Problem


def read_npz(data: bytes | BinaryIO, name: str, max_bytes: int | None = None) -> dict[str, np.ndarray]:
    """Arrays of an `.npz` part (a file is read in place), at most `max_bytes` of them
    (default: the settings' `max_npz_bytes`)."""
    return npz.read_npz(data, name, Settings().max_npz_bytes if max_bytes is None else max_bytes)


def settings_of(request: Request) -> Settings:
    return request.app.state.settings


def limits(request: Request) -> Limits:
    """The upload bounds validation applies (`memories.validation.Limits`)."""
    s = settings_of(request)
    return Limits(
        max_samples=s.max_samples,
        max_xml_entity_bytes=s.max_xml_entity_bytes,
        max_decompressed_bytes=s.max_decompressed_bytes,
        max_decompression_ratio=s.max_decompression_ratio,
        decompression_allowance=s.decompression_allowance,
        max_chunk_bytes=s.max_chunk_bytes,
        max_archive_members=s.max_archive_members,
    )


def _max_part_size(request: Request) -> int:
    """A part may be as large as the whole body may be (`Settings.max_part`)."""
    return settings_of(request).max_part


def json_too_large(size: int, limit: int, where: str = "") -> TooLarge:
    detail = (
        f"the JSON document is {size} bytes, more than {limit} (ROBOMEMORY_MAX_JSON); "
        "send big arrays as .npz parts of a multipart upload"
    )
    return TooLarge([Violation(where, detail)], "JSON document too large")


def decode_json(request: Request, data: bytes, where: str = "") -> Any:
    """`loads` with the JSON size bound."""
    limit = settings_of(request).max_json
    if len(data) > limit:
        raise json_too_large(len(data), limit, where)
    return loads(data)


@asynccontextmanager
async def spooled_parts(request: Request, filename: str | None = None) -> AsyncIterator[dict[str, Path]]:
    """Every part of an import as a temporary file (name -> path): a raw body is streamed to disk
    as it arrives, multipart parts are copied out of starlette's spool; memory stays bounded
    however large a bag is. The files are removed afterwards."""
    with scratch_dir("upload") as tmp:
        files: dict[str, Path] = {}
        if request.headers.get("content-type", "").startswith("multipart/form-data"):
            form = await request.form(max_part_size=_max_part_size(request))
            for i, (key, value) in enumerate(form.multi_items()):
                target = Path(tmp) / f"part{i}"
                if hasattr(value, "read"):
                    await value.seek(0)
                    await run_in_threadpool(_copy, value.file, target)
                    files[value.filename or key] = target
                else:
                    target.write_text(value)
                    files[key] = target
        else:
            target = Path(tmp) / "body"
            with target.open("wb") as out:
                async for chunk in request.stream():
                    out.write(chunk)
            files[filename or ""] = target
        yield {k: v for k, v in files.items() if v.stat().st_size > 0}


def _copy(src: BinaryIO, target: Path) -> None:
    with target.open("wb") as out:
        shutil.copyfileobj(src, out, 1 << 20)


def _is_npz(key: str, filename: str) -> bool:
    return filename.endswith(".npz") or key.endswith(".npz") or key in ("arrays", "npz")


def inflight(request: Request) -> InFlight:
    """The app's budget of decoded array bytes in flight (made on first use)."""
    state = request.app.state
    found = getattr(state, "inflight", None)
    if found is None:
        found = state.inflight = InFlight(settings_of(request).max_inflight_bytes)
    return found


def busy(exc: Busy) -> Problem:
    """503 with `Retry-After` for work the process-wide budget cannot take right now."""
    retry = str(max(1, round(exc.retry_after)))
    return Problem.at(503, "Busy", "", str(exc), summary=f"{exc}; retry in {retry} s", headers={"Retry-After": retry})


def npz_budget(settings: Settings, compressed: int) -> Budget:
    """What `.npz` parts of `compressed` bytes may decompress to together."""
    return Budget.of(
        compressed,
        most=settings.max_npz_bytes,
        most_setting="ROBOMEMORY_MAX_NPZ_BYTES",
        ratio=settings.max_decompression_ratio,
        allowance=settings.decompression_allowance,
    )


def _part_size(value: Any) -> int:
    if hasattr(value, "file"):
        value.file.seek(0, 2)
        size = value.file.tell()
        value.file.seek(0)
        return size
    return len(value.encode())


def _part_source(value: Any) -> bytes | BinaryIO:
    if hasattr(value, "file"):
        value.file.seek(0)
        return value.file
    return value.encode()


def _read_arrays(parts: list[tuple[str, Any]], budget: Budget) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for name, value in parts:
        got = npz.read_npz(_part_source(value), name, budget.left, budget.setting)
        budget.used += sum(a.nbytes for a in got.values())
        arrays.update(got)
    return arrays


def _declared(parts: list[tuple[str, Any]]) -> int:
    return sum(npz.declared_bytes(_part_source(value), name) for name, value in parts)


@asynccontextmanager
async def json_upload(
    request: Request, part: str, missing: str, refuse: Callable[[bytes], None] | None = None
) -> AsyncIterator[tuple[Any, dict[str, np.ndarray]]]:
    """(decoded JSON, arrays) from a JSON body, or from multipart with the JSON in part `part`
    (or any `.json` file) and `.npz` array parts, each read in place from its spooled file.
    A multipart body without the JSON part is a 422 saying `missing`; `refuse(json bytes)`
    may reject a body before it is decoded (with a better message than "invalid JSON").
    The arrays' declared bytes stay reserved (`service.inflight`) until the block ends: use
    them, and store them, inside it."""
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        body = await request.body()
        if refuse is not None:
            refuse(body)
        yield await run_in_threadpool(decode_json, request, body), {}
        return
    form = await request.form(max_part_size=_max_part_size(request))
    doc_bytes: bytes | None = None
    npz_parts: list[tuple[str, Any]] = []
    for key, value in form.multi_items():
        fname = getattr(value, "filename", None) or ""
        if _is_npz(key, fname):
            npz_parts.append((fname or key, value))
        elif key == part or fname.endswith(".json"):
            doc_bytes = await value.read() if hasattr(value, "read") else value.encode()
    if doc_bytes is None:
        raise InvalidMemory([Violation("", missing)], f"Missing {part} part")
    if refuse is not None:
        refuse(doc_bytes)
    budget = npz_budget(settings_of(request), sum(_part_size(v) for _, v in npz_parts))
    declared = await run_in_threadpool(_declared, npz_parts) if npz_parts else 0
    budget.check(declared, "the .npz parts")
    with inflight(request).reserve(declared, "the .npz parts"):
        arrays = await run_in_threadpool(_read_arrays, npz_parts, budget) if npz_parts else {}
        yield await run_in_threadpool(decode_json, request, doc_bytes), arrays


def read_json_upload(request: Request, part: str, missing: str, refuse: Callable[[bytes], None] | None = None) -> Any:
    """`json_upload` as an `async with` block (the name the routes know)."""
    return json_upload(request, part, missing, refuse)


def read_memory_upload(request: Request) -> Any:
    """(decoded v1 document, arrays) from a JSON or multipart upload, as an `async with` block."""
    return json_upload(
        request, "memory", "multipart upload needs a `memory` part holding the v1 JSON", refuse=_refuse_foreign
    )


def _refuse_foreign(body: bytes) -> None:
    """An OWL log, a bag or a dump sent to `POST /memories` is pointed at the importer."""
    from memories.importers.parts import foreign_format

    fmt = foreign_format(body)
    if fmt is not None:
        raise InvalidMemory(
            [
                Violation(
                    "",
                    f"this looks like {fmt} data, not a v1 JSON memory: send it to POST /memories/import "
                    f"(?format={fmt}), or `robomemory load FILE`",
                )
            ],
            "Not a v1 memory",
        )
