"""The guards that act on a request's headers, on both stores: the body bound chosen on exactly
one Content-Type (none, two, or a type that is no upload all get the small bound), and with
authentication off only requests that name this machine (DNS rebinding), in process and over
real HTTP."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from memories.store import open_store
from memories.store.base import Store
from service.app import create_app
from service.config import Settings
from tests.conftest import store_url
from tests.factories import memory_doc
from tests.test_accept_security import serving

KiB = 1024
JSON_LIMIT = 64 * KiB
BODY_LIMIT = 1024 * KiB
ROUTES = ["/query", "/sparql", "/esec/similarity", "/esec/classify", "/memories", "/memories/m1/poses", "/tokens"]


@pytest.fixture(scope="module", params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def store(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Store]:
    s = open_store(store_url(request, request.param, tmp_path_factory.mktemp("guards")))
    yield s
    s.close()


@pytest.fixture(scope="module")
def c(store: Store) -> Iterator[TestClient]:
    app = create_app(Settings(max_json=JSON_LIMIT, max_body=BODY_LIMIT), store)
    with TestClient(app) as client:
        assert client.post("/memories?replace=true", json=memory_doc("m1")).status_code in (200, 201)
        yield client


def big_json(size: int) -> bytes:
    """A JSON document of about `size` bytes that every JSON route would try to parse."""
    return json.dumps({"memory": "m1", "query": "ASK {}", "pad": "x" * size}).encode()


def problem(r, status: int, pointer: str = "") -> dict:  # noqa: ANN001
    assert r.status_code == status, (r.status_code, r.text[:300])
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert body["errors"][0]["pointer"] == pointer
    return body


# ------------------------------------------------------------------ one Content-Type, one bound
@pytest.mark.parametrize("path", ROUTES)
def test_a_body_without_content_type_is_refused_before_reading(c: TestClient, path: str) -> None:
    problem(c.post(path, content=big_json(2 * JSON_LIMIT)), 415, "/header/content-type")
    problem(c.post(path, content=b"{}"), 415, "/header/content-type")


@pytest.mark.parametrize("path", ROUTES)
@pytest.mark.parametrize(
    "types",
    [
        ("application/json", "application/octet-stream"),
        ("application/octet-stream", "application/json"),
        ("application/json", "application/json"),
    ],
)
def test_two_content_types_are_refused(c: TestClient, path: str, types: tuple[str, str]) -> None:
    headers = [("content-type", t) for t in types]
    problem(c.post(path, content=big_json(2 * JSON_LIMIT), headers=headers), 400, "/header/content-type")


@pytest.mark.parametrize("path", ROUTES)
@pytest.mark.parametrize(
    "content_type",
    [
        "application/json",
        "APPLICATION/JSON; charset=utf-8",
        "application/problem+json",
        "application/sparql-query",
        "text/plain",
        "application/x-www-form-urlencoded",
        "application/json, application/octet-stream",
        "made/up",
    ],
)
def test_every_body_that_is_no_upload_has_the_json_bound(c: TestClient, path: str, content_type: str) -> None:
    r = c.post(path, content=big_json(2 * JSON_LIMIT), headers={"content-type": content_type})
    assert "ROBOMEMORY_MAX_JSON" in problem(r, 413)["detail"]


@pytest.mark.parametrize("value", ["", " ", ";charset=utf-8"])
def test_an_empty_content_type_counts_as_none(c: TestClient, value: str) -> None:
    r = c.post("/query", content=b'{"find": {"actions": {}}}', headers={"content-type": value})
    problem(r, 415, "/header/content-type")


def test_a_chunked_body_without_length_is_counted(c: TestClient) -> None:
    def chunks() -> Iterator[bytes]:
        data = big_json(2 * JSON_LIMIT)
        for i in range(0, len(data), 4096):
            yield data[i : i + 4096]

    r = c.post("/query", content=chunks(), headers={"content-type": "application/json"})
    problem(r, 413)


def test_an_upload_type_is_bounded_by_the_body_limit_and_never_parsed_as_json(c: TestClient) -> None:
    raw = {"content-type": "application/octet-stream"}
    for path in ("/query", "/sparql", "/esec/similarity"):
        r = c.post(path, content=big_json(2 * JSON_LIMIT), headers=raw)
        assert r.status_code in (415, 422), (path, r.status_code, r.text[:200])
    r = c.post("/query", content=big_json(2 * BODY_LIMIT), headers=raw)
    assert "ROBOMEMORY_MAX_BODY" in problem(r, 413)["detail"]


def test_the_bounded_routes_still_answer(c: TestClient) -> None:
    r = c.post("/query", json={"memory": "m1", "find": {"actions": {}}})
    assert r.status_code == 200 and r.json()["total"] >= 1
    r = c.post("/sparql?memory=m1", content=b"ASK { ?s ?p ?o }", headers={"content-type": "application/sparql-query"})
    assert r.status_code == 200 and r.json()["boolean"] is True


# ------------------------------------------------------------------ DNS rebinding, auth off
REBOUND = [
    "rebind.attacker.example:8000",
    "127.0.0.1.attacker.example",
    "localhost.attacker.example:8000",
    "127.0.0.1:8000@attacker.example",
    "[::1].attacker.example",
    "2130706433",
    "0x7f000001",
    "127.1",
    "0.0.0.0:8000",
    "[fe80::1]",
    "",
]
LOCAL = ["localhost", "LOCALHOST:8000", "localhost.", "127.0.0.1:8000", "127.8.9.10", "[::1]:8000"]
LOCAL += ["[::ffff:127.0.0.1]", "[0:0:0:0:0:0:0:1]:8000"]


@pytest.fixture(scope="module")
def local_client(store: Store) -> Iterator[TestClient]:
    app = create_app(Settings(allowed_hosts=["robots.lab.example"]), store)
    with TestClient(app, base_url="http://127.0.0.1:8000", client=("127.0.0.1", 40000)) as client:
        assert client.post("/memories?replace=true", json=memory_doc("m1")).status_code in (200, 201)
        yield client


@pytest.mark.parametrize("host", REBOUND)
def test_a_rebound_name_is_refused_and_changes_nothing(local_client: TestClient, host: str) -> None:
    headers = {"host": host, "origin": f"http://{host}"}
    r = local_client.delete("/memories/m1", headers=headers)
    assert r.status_code in (403, 421), r.text  # an empty Host makes a foreign origin of its own
    problem(local_client.get("/memories/m1", headers={"host": host}), 421, "/header/host")
    assert local_client.get("/memories/m1").status_code == 200


@pytest.mark.parametrize("host", [*LOCAL, "robots.lab.example:8000", "Robots.Lab.Example."])
def test_loopback_and_configured_names_are_served(local_client: TestClient, host: str) -> None:
    assert local_client.get("/memories/m1", headers={"host": host}).status_code == 200


def test_two_host_headers_are_refused(local_client: TestClient) -> None:
    headers = [("host", "127.0.0.1:8000"), ("host", "rebind.attacker.example")]
    problem(local_client.get("/memories/m1", headers=headers), 421, "/header/host")


def raw_http(port: int, head: str) -> str:
    """The status line and headers the server answers to `head` (a request without its body)."""
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(head.encode("latin-1"))
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    return data.decode("latin-1")


def test_over_http_rebinding_is_refused_and_no_body_is_read_without_one_type(tmp_path: Path) -> None:
    with serving(tmp_path / "store") as live:
        with live.client() as c:
            assert c.post("/memories", json=memory_doc("m1")).status_code == 201
            evil = f"rebind.attacker.example:{live.port}"
            r = c.delete("/memories/m1", headers={"Host": evil, "Origin": f"http://{evil}"})
            assert r.status_code == 421, r.text
            assert c.get("/memories/m1").status_code == 200
            assert c.get("/memories/m1", headers={"Host": f"[::1]:{live.port}"}).status_code == 200
            # uvicorn takes the client's name from X-Forwarded-For sent from 127.0.0.1: no way around
            for forwarded in ("testclient", "127.0.0.1", "localhost"):
                headers = {"Host": evil, "X-Forwarded-For": forwarded}
                assert c.get("/memories/m1", headers=headers).status_code == 421, forwarded
            assert c.get("/memories/m1", headers={"Host": evil, "Forwarded": "for=testclient"}).status_code == 421
        # headers declaring 100 MB and no type: answered at once, the body never sent
        head = f"POST /query HTTP/1.1\r\nHost: 127.0.0.1:{live.port}\r\nContent-Length: 100000000\r\n\r\n"
        assert raw_http(live.port, head).startswith("HTTP/1.1 415")
        two = (
            f"POST /query HTTP/1.1\r\nHost: 127.0.0.1:{live.port}\r\nContent-Type: application/json\r\n"
            "Content-Type: application/octet-stream\r\nContent-Length: 100000000\r\n\r\n"
        )
        assert raw_http(live.port, two).startswith("HTTP/1.1 400")
        sparql = (
            f"POST /sparql?memory=m1 HTTP/1.1\r\nHost: 127.0.0.1:{live.port}\r\n"
            "Content-Type: application/sparql-query\r\nContent-Length: 40000000\r\n\r\n"
        )
        assert raw_http(live.port, sparql).startswith("HTTP/1.1 413")
