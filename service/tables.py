"""Tables out: the JSON answers of `/query`, the listings and `/analytics/*` as CSV or Parquet.

Asked for with `?format=csv|parquet` or `Accept: text/csv | application/vnd.apache.parquet`, as
NEEMQuery hands out pandas frames. Plain ASGI middleware (like `service.limits`): the route
answers JSON as always, and its rows are turned into a typed pyarrow table. Which part of an
answer is the table is a registry of shapes (`TABLE_SHAPES`): `rows`/`items` lists, a query's
aggregate `groups`, a co-occurrence matrix (long form: row, column, count), the summary's
per-memory list. Nested objects become dotted columns (`pose.position` stays a list column in
Parquet, JSON text in CSV); numbers keep float64, counts int64, times float64 seconds.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from typing import Any
from urllib.parse import parse_qsl, urlencode

MEDIA = {"csv": "text/csv; charset=utf-8", "parquet": "application/vnd.apache.parquet"}
ACCEPT = {"text/csv": "csv", "application/vnd.apache.parquet": "parquet", "application/x-parquet": "parquet"}
#: path prefixes whose answers can be tables; `format` means something else on the others (export, import)
TABLE_PATHS = ("/query", "/analytics/", "/memories")
NOT_TABLES = ("/export", "/import", "/esec", "/frames", "/pose", "/geometry", "/consistency", "/derive")


def _matrix(answer: dict[str, Any]) -> list[dict[str, Any]]:
    return [
        {"row": r, "column": c, "count": int(n)}
        for r, counts in zip(answer["rows"], answer["counts"], strict=True)
        for c, n in zip(answer["cols"], counts, strict=True)
    ]


#: (test, rows) pairs, first match wins
TABLE_SHAPES: list[tuple[Callable[[dict], bool], Callable[[dict], list[dict]]]] = [
    (lambda a: "counts" in a and "cols" in a and "rows" in a, _matrix),
    (lambda a: isinstance(a.get("rows"), list), lambda a: a["rows"]),
    (lambda a: isinstance(a.get("items"), list), lambda a: a["items"]),
    (lambda a: isinstance(a.get("groups"), list), lambda a: a["groups"]),
    (lambda a: isinstance(a.get("memories"), list), lambda a: a["memories"]),
    (lambda a: "aggregate" in a, lambda a: [{k: v for k, v in a.items() if not isinstance(v, dict | list)}]),
]


def flatten(row: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def rows_of(answer: Any) -> list[dict[str, Any]] | None:
    if isinstance(answer, list):
        return [flatten(r) if isinstance(r, dict) else {"value": r} for r in answer]
    if not isinstance(answer, dict):
        return None
    for test, rows in TABLE_SHAPES:
        if test(answer):
            return [flatten(r) if isinstance(r, dict) else {"value": r} for r in rows(answer)]
    return None


def to_table(rows: list[dict[str, Any]]):
    """A typed pyarrow table; a column mixing types (or holding objects in lists) becomes JSON text."""
    import pyarrow as pa

    names = list(dict.fromkeys(k for r in rows for k in r))
    columns = {}
    for name in names:
        values = [r.get(name) for r in rows]
        try:
            columns[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            columns[name] = pa.array([None if v is None else json.dumps(v) for v in values], pa.string())
        if pa.types.is_null(columns[name].type):
            columns[name] = columns[name].cast(pa.string())
        elif pa.types.is_integer(columns[name].type):
            columns[name] = columns[name].cast(pa.int64())
    return pa.table(columns) if columns else pa.table({})


def encode(rows: list[dict[str, Any]], fmt: str) -> bytes:
    import pyarrow as pa

    table = to_table(rows)
    buf = io.BytesIO()
    if fmt == "parquet":
        import pyarrow.parquet as pq

        pq.write_table(table, buf)
        return buf.getvalue()
    import pyarrow.csv as pcsv

    # CSV has no list type: nested lists go out as JSON text
    for i, field in enumerate(table.schema):
        if pa.types.is_list(field.type) or pa.types.is_struct(field.type):
            text = pa.array([None if v is None else json.dumps(v) for v in table.column(i).to_pylist()], pa.string())
            table = table.set_column(i, field.name, text)
    pcsv.write_csv(table, buf)
    return buf.getvalue()


def wanted(scope: dict[str, Any]) -> tuple[str | None, bytes]:
    """(table format or None, query string without `format`) for a request."""
    path = scope.get("path", "")
    query = scope.get("query_string", b"")
    if not path.startswith(TABLE_PATHS) or any(p in path for p in NOT_TABLES):
        return None, query
    if b"format" in query or b"%" in query:  # else no `format` to parse out (most requests)
        pairs = parse_qsl(query.decode("latin-1"), keep_blank_values=True)
        fmt = next((v for k, v in pairs if k == "format"), None)
        if fmt in MEDIA:
            return fmt, urlencode([(k, v) for k, v in pairs if k != "format"]).encode("latin-1")
        if fmt is not None:
            return None, query
    accept = accepted(scope.get("headers") or ())
    for media, name in ACCEPT.items():
        if media in accept:
            return name, query
    return None, query


def accepted(headers: Any) -> str:
    """The request's `Accept` header (the last one, as a dict of the list would keep), or ''."""
    value = b""
    for key, v in headers:
        if key == b"accept":
            value = v
    return value.decode("latin-1")


class Tables:
    """ASGI middleware: JSON answers to CSV/Parquet when the request asks for a table."""

    def __init__(self, app: Any):
        self.app = app

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        fmt, query = wanted(scope)
        if fmt is None:
            await self.app(scope, receive, send)
            return
        headers = [(k, v) for k, v in scope["headers"] if k != b"accept"] + [(b"accept", b"application/json")]
        scope = {**scope, "query_string": query, "headers": headers}
        start: dict[str, Any] = {}
        body = bytearray()

        async def capture(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                start.update(message)
            elif message["type"] == "http.response.body":
                body.extend(message.get("body", b""))

        await self.app(scope, receive, capture)
        answered = dict(start.get("headers") or [])
        is_json = answered.get(b"content-type", b"").startswith(b"application/json")
        rows = rows_of(json.loads(body)) if start.get("status") == 200 and is_json else None
        if rows is None:  # errors (problem+json) and non-table answers pass unchanged
            await send(start)
            await send({"type": "http.response.body", "body": bytes(body)})
            return
        out = encode(rows, fmt)
        name = scope["path"].strip("/").replace("/", "_") or "answer"
        await send(
            {
                "type": "http.response.start",
                "status": 200,
                "headers": [
                    (b"content-type", MEDIA[fmt].encode()),
                    (b"content-length", str(len(out)).encode()),
                    (b"content-disposition", f'attachment; filename="{name}.{fmt}"'.encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": out})
