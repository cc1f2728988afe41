"""Tables out: the JSON answers of `/query`, the listings and `/analytics/*` as CSV or Parquet.

Asked for with `?format=csv|parquet` or `Accept: text/csv | application/vnd.apache.parquet`, as
NEEMQuery hands out pandas frames, of a route that declares it answers tables: its 200 answer
lists the table media types (`answers_tables(...)` in the route's `responses`, which the OpenAPI
document shows). The format is chosen from that declaration and the request (`format` first,
then `Accept`), the route found as the router finds it (Starlette's `Route.matches`), never
from fragments of the path: any memory id works, and `format` keeps its own meaning on a route
that declares no table (the export's `format=turtle`). A `format` the route does not declare
is a 422 pointing at it. Plain ASGI middleware (like `service.limits`): the route answers JSON
as always, and its rows are turned into a typed pyarrow table; an answer `encodings.Json`
encoded from plain data is taken as that data (`TABLE_SCOPE_KEY`), not parsed back from JSON. Which part of an
answer is the table is a registry of shapes (`TABLE_SHAPES`): `rows`/`items` lists, a query's
aggregate `groups`, a co-occurrence matrix (long form: row, column, count), the summary's
per-memory list. Nested objects become dotted columns (`pose.position` stays a list column in
Parquet, JSON text in CSV); numbers keep float64, counts int64, times float64 seconds.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable, Sequence
from typing import Any
from urllib.parse import parse_qsl, urlencode

import orjson
from starlette.routing import Match

from service.encodings import TABLE_SCOPE_KEY, json_bytes
from service.problems import MEDIA_TYPE, Problem

MEDIA = {"csv": "text/csv; charset=utf-8", "parquet": "application/vnd.apache.parquet"}
ACCEPT = {"text/csv": "csv", "application/vnd.apache.parquet": "parquet", "application/x-parquet": "parquet"}
#: the media type a route declares for each table format (its 200 answer's `content` keys)
DECLARED = {"csv": "text/csv", "parquet": "application/vnd.apache.parquet"}
FORMATS = tuple(DECLARED)


def answers_tables(responses: dict | None = None, formats: Sequence[str] = FORMATS) -> dict:
    """A route's `responses` with its 200 answer declaring the table `formats` too (the route's
    declaration that it answers tables, read by `Tables` and shown in the OpenAPI document)."""
    out = {k: dict(v) for k, v in (responses or {}).items()}
    ok = out.setdefault(200, {})
    content = {**ok.get("content", {"application/json": {}})}
    for fmt in formats:
        content[DECLARED[fmt]] = {"schema": {"type": "string", "format": "binary" if fmt == "parquet" else "text"}}
    ok["content"] = content
    ok.setdefault("description", "Successful Response")
    return out


def declared(route: Any) -> tuple[str, ...]:
    """The table formats a route declares (none: it answers no tables)."""
    responses = getattr(route, "responses", None) or {}
    content = (responses.get(200) or responses.get("200") or {}).get("content") or {}
    return tuple(fmt for fmt, media in DECLARED.items() if media in content)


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
            columns[name] = pa.array([None if v is None else json_bytes(v).decode() for v in values], pa.string())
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


class Refused(Exception):
    """A `format` the route does not answer."""

    def __init__(self, fmt: str, formats: Sequence[str]):
        self.fmt, self.formats = fmt, formats


def asked(scope: dict[str, Any]) -> tuple[str | None, list[tuple[str, str]] | None, str]:
    """(the `format` asked for or None, the other query pairs when it was, the `Accept` header)."""
    query = scope.get("query_string", b"")
    fmt, rest = None, None
    if b"format" in query or b"%" in query:  # else no `format` to parse out (most requests)
        pairs = parse_qsl(query.decode("latin-1"), keep_blank_values=True)
        fmt = next((v for k, v in pairs if k == "format"), None)
        rest = [(k, v) for k, v in pairs if k != "format"]
    return fmt, rest, accepted(scope.get("headers") or ())


def choose(formats: Sequence[str], fmt: str | None, accept: str) -> str | None:
    """The table format of a route declaring `formats`: the asked `format` (`Refused` if it is
    not one of them), else the first table media type in `Accept` the route declares, else None."""
    if fmt is not None:
        if fmt not in formats:
            raise Refused(fmt, formats)
        return fmt
    for media, name in ACCEPT.items():
        if media in accept and name in formats:
            return name
    return None


def route_formats(routes: Sequence[Any], scope: dict[str, Any]) -> tuple[str, ...]:
    """The formats declared by the route the router would pick for `scope` (the first full match,
    as Starlette's router picks), none if that route declares none."""
    for route in routes:
        match, _ = route.matches(scope)
        if match is Match.FULL:
            return declared(route)
    return ()


def wanted(scope: dict[str, Any], routes: Sequence[Any]) -> tuple[str | None, bytes]:
    """(table format or None, query string without `format`) for a request to `routes`."""
    query = scope.get("query_string", b"")
    fmt, rest, accept = asked(scope)
    if fmt is None and not any(media in accept for media in ACCEPT):
        return None, query  # no table asked for: the route is not even looked up (most requests)
    formats = route_formats(routes, scope)
    if not formats:
        return None, query  # `format` is the route's own (or unknown to it)
    chosen = choose(formats, fmt, accept)
    if chosen is None:
        return None, query
    return chosen, query if rest is None else urlencode(rest).encode("latin-1")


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
        app = scope.get("app")
        routes = getattr(getattr(app, "router", None), "routes", ())
        try:
            fmt, query = wanted(scope, routes)
        except Refused as refused:
            await refuse(send, refused)
            return
        if fmt is None:
            await self.app(scope, receive, send)
            return
        headers = [(k, v) for k, v in scope["headers"] if k != b"accept"] + [(b"accept", b"application/json")]
        plain: dict[str, Any] = {}  # `encodings.Json` leaves its content here
        scope = {**scope, "query_string": query, "headers": headers, TABLE_SCOPE_KEY: plain}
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
        ok = start.get("status") == 200 and is_json
        rows = rows_of(plain["content"] if "content" in plain else orjson.loads(body)) if ok else None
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


async def refuse(send: Any, refused: Refused) -> None:
    """422 for a `format` the route does not declare, pointing at it."""
    detail = f"format {refused.fmt!r} is not one this route answers: {', '.join(refused.formats)} (or JSON by default)"
    body = json.dumps(Problem.at(422, "Unknown table format", "/query/format", detail).body()).encode()
    head = [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": 422, "headers": head})
    await send({"type": "http.response.body", "body": body})
