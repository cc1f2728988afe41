"""Columnar answers in the media type a client asks for: JSON, `.npz` or Arrow.

A batch of poses is a handful of equal-length columns (`t`, `position[n][3]`, `orientation[n][4]`,
`stale_for`, optionally `entity`) plus a few scalars (`frame`, `relative_to`, ...). Encoders are
entries of `ENCODERS` (media type -> function of columns and scalars to bytes); `negotiate`
picks one from the `Accept` header (or an explicit `format` name), JSON when nothing matches.
Arrays go out as they are: orjson writes numpy arrays natively, `.npz` is numpy's own container
(uncompressed: compression costs more CPU than loopback bandwidth saves), Arrow is one IPC stream
whose schema metadata holds the scalars.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import orjson
from starlette.responses import Response

Columns = Mapping[str, np.ndarray]
Scalars = Mapping[str, Any]

JSON = "application/json"
NPZ = "application/x-npz"
ARROW = "application/vnd.apache.arrow.stream"


def json_bytes(content: Any) -> bytes:
    """Plain data (numpy arrays too) as JSON, by orjson."""
    return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY)


#: the scope key under which `service.tables` asks a `Json` answer for its plain content
TABLE_SCOPE_KEY = "robomemory.table_content"


class Json(Response):
    """A JSON answer encoded once, by orjson (numpy arrays too), for routes that build their
    answer as plain data: no response-model validation pass, no second encoder. JSON already
    encoded (bytes) goes out as it is. Asked for a table (`service.tables`), it also hands its
    plain content over, so the table is built without parsing the JSON back."""

    media_type = JSON

    def __init__(
        self,
        content: Any = None,
        status_code: int = 200,
        headers: Mapping[str, str] | None = None,
        media_type: str | None = None,
        background: Any = None,
    ) -> None:
        self.plain = content
        super().__init__(content, status_code, headers, media_type, background)

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        wants = scope.get(TABLE_SCOPE_KEY)
        if wants is not None and not isinstance(self.plain, bytes | bytearray):
            wants["content"] = self.plain
        await super().__call__(scope, receive, send)

    def render(self, content: Any) -> bytes:
        return content if isinstance(content, bytes) else json_bytes(content)

    def init_headers(self, headers: Mapping[str, str] | None = None) -> None:
        """The two headers Starlette's `init_headers` gives a plain answer, built directly (it is
        every pose answer's); any other answer (own headers, another type, no body) is Starlette's."""
        if headers is not None or self.media_type != JSON or self.status_code < 200 or self.status_code in (204, 304):
            super().init_headers(headers)
            return
        self.raw_headers = [(b"content-length", b"%d" % len(self.body)), (b"content-type", _JSON_BYTES)]


_JSON_BYTES = JSON.encode("latin-1")


#: what a route answering `Json` declares, for the OpenAPI document
JSON_OBJECT = {200: {"content": {JSON: {"schema": {"type": "object"}}}}}


def to_json(columns: Columns, scalars: Scalars) -> bytes:
    """`{scalars..., column: [...]}`: 2-D columns become lists of rows (`position[n][3]`)."""
    plain = {k: (v.tolist() if v.dtype == object else v) for k, v in columns.items()}
    return json_bytes({**scalars, **plain})


def npy_member(arr: np.ndarray) -> tuple[bytes, memoryview | bytes]:
    """An array as the `.npy` file `np.save` writes: numpy's header, then the array's bytes, as
    a view of its own memory where it has a plain layout (no copy of a million poses)."""
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, np.lib.format.header_data_from_array_1_0(arr))
    plain = arr.ndim > 0 and arr.flags.c_contiguous and arr.dtype.kind in "fiub"
    return head.getvalue(), memoryview(arr.reshape(-1)).cast("B") if plain else arr.tobytes()


def to_npz(columns: Columns, scalars: Scalars) -> bytes:
    """One array per column; the scalars as a JSON string array `meta` (np.load needs no pickle).

    What `np.savez` writes (stored, not compressed), but each member goes into the archive
    straight from the array's memory: `np.savez` copies every array in chunks on the way, which
    for a batch of a million poses costs more than the archive's checksum."""
    arrays = {"meta": np.array(json.dumps(dict(scalars)))}
    arrays.update({k: np.ascontiguousarray(v.astype(str) if v.dtype == object else v) for k, v in columns.items()})
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
        for name, arr in arrays.items():
            head, data = npy_member(arr)
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                member.write(head)
                member.write(data)
    return buf.getvalue()


def to_arrow(columns: Columns, scalars: Scalars) -> bytes:
    """An Arrow IPC stream: 1-D columns as they are, (n, k) columns as `fixed_size_list<k>`."""
    import pyarrow as pa

    fields, arrays = [], []
    for name, values in columns.items():
        if values.ndim == 2:
            flat = pa.array(np.ascontiguousarray(values).reshape(-1))
            arr = pa.FixedSizeListArray.from_arrays(flat, values.shape[1])
        elif values.dtype == object or values.dtype.kind == "U":
            arr = pa.array(values.tolist(), type=pa.string())
        else:
            arr = pa.array(values)
        fields.append(pa.field(name, arr.type))
        arrays.append(arr)
    meta = {k: json.dumps(v) for k, v in scalars.items()}
    batch = pa.record_batch(arrays, schema=pa.schema(fields, metadata=meta))
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, batch.schema) as writer:
        writer.write_batch(batch)
    return bytes(sink.getvalue())


#: media type -> encoder; the first is the default
ENCODERS: dict[str, Callable[[Columns, Scalars], bytes]] = {JSON: to_json, NPZ: to_npz, ARROW: to_arrow}
#: short names for `?format=` (and the body's `format`)
FORMATS = {"json": JSON, "npz": NPZ, "arrow": ARROW}


def negotiate(accept: str | None, format_name: str | None = None) -> str:
    """The media type to answer in: an explicit format name wins, else the first type of the
    `Accept` header (by q-value) that has an encoder, else JSON."""
    if format_name is not None:
        return FORMATS[format_name]
    ranked: list[tuple[float, int, str]] = []
    for i, part in enumerate((accept or "").split(",")):
        media, *params = (p.strip() for p in part.split(";"))
        q = 1.0
        for p in params:
            if p.startswith("q="):
                try:
                    q = float(p[2:])
                except ValueError:
                    q = 0.0
        if media in ENCODERS and q > 0:
            ranked.append((-q, i, media))
    return min(ranked)[2] if ranked else JSON


def encode(media: str, columns: Columns, scalars: Scalars) -> bytes:
    return ENCODERS[media](columns, scalars)
