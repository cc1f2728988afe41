"""gzip for the big answers a page waits for (service.compression): which clients get it, from
what size, and that the timeline of a big memory decompresses to the same JSON."""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient
from starlette.requests import Request

from memories.store.sqlite import SQLiteStore
from service import compression
from service.app import create_app
from service.config import Settings
from tests.factories import memory_doc


def request(accept_encoding: str | None) -> Request:
    headers = [] if accept_encoding is None else [(b"accept-encoding", accept_encoding.encode())]
    return Request({"type": "http", "method": "GET", "path": "/", "headers": headers, "query_string": b""})


@pytest.mark.parametrize(
    ("header", "accepted"),
    [
        ("gzip", True),
        ("gzip, deflate, br, zstd", True),
        ("br;q=1.0, gzip;q=0.8", True),
        ("*", True),
        (None, False),
        ("identity", False),
        ("br", False),
        ("gzip;q=0", False),
        ("gzip; q=0.0, br", False),
    ],
)
def test_which_clients_get_gzip(header: str | None, accepted: bool):
    assert compression.accepts_gzip(request(header)) is accepted


def test_only_big_bodies_are_compressed_and_the_answer_varies_by_encoding():
    small, big = b"x" * (compression.MIN_SIZE - 1), b'{"a": 1}' * compression.MIN_SIZE
    for body, packed in ((small, False), (big, True)):
        r = compression.gzipped(request("gzip"), body, "application/json")
        assert r.headers["vary"] == "Accept-Encoding"
        assert ("content-encoding" in r.headers) is packed
        assert (gzip.decompress(r.body) if packed else r.body) == body
    assert "content-encoding" not in compression.gzipped(request("identity"), big, "application/json").headers


@pytest.fixture()
def client(tmp_path) -> Iterator[TestClient]:
    store = SQLiteStore(tmp_path)
    with TestClient(create_app(Settings(), store)) as c:
        yield c
    store.close()


def test_the_timeline_of_a_big_memory_is_gzipped_and_the_same_json(client: TestClient):
    doc = memory_doc("big")
    reach = {"type": "Reaching", "status": "succeeded"}
    doc["actions"] = [{"id": f"a{i}", "start": float(i), "end": i + 0.5, **reach} for i in range(2000)]
    doc["memory"]["end"] = 2001.0
    assert client.post("/memories", json=doc).status_code == 201
    url = "/analytics/memories/big/timeline"
    with client.stream("GET", url, headers={"Accept-Encoding": "gzip"}) as r:
        packed = b"".join(r.iter_raw())
        assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
        assert r.headers["content-type"] == "application/json"
    plain = client.get(url, headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and len(packed) < len(plain.content) / 4
    assert json.loads(gzip.decompress(packed)) == plain.json()
    assert len(plain.json()["actions"]) == 2000
    small = client.get("/analytics/memories/missing/timeline")
    assert small.status_code == 404 and small.headers["content-type"] == "application/problem+json"


def test_the_timeline_is_kept_per_memory_version(client: TestClient):
    doc = memory_doc("kept")
    assert client.post("/memories", json=doc).status_code == 201
    url = "/analytics/memories/kept/timeline"
    first = client.get(url).json()
    assert client.get(url).json() == first  # the kept encoding
    doc["actions"] = doc["actions"][:1]
    assert client.post("/memories?replace=true", json=doc).status_code in (200, 201)
    assert [a["id"] for a in client.get(url).json()["actions"]] == [doc["actions"][0]["id"]]
    assert client.delete("/memories/kept").status_code == 204
    assert client.get(url).status_code == 404
