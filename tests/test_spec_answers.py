"""Answers the OpenAPI spec declares, on both stores: every undeclared method of every path is a
405 whose `Allow` names the path's methods, `esec?format=text` is declared text/plain, window
parameters declare the pattern the server checks (the empty one refused by both), analytics
refuse the empty `memory=` the spec forbids, and public routes stay public whatever bearer token
is sent."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from memories import tokens
from memories.store import open_store
from memories.store.base import Store
from memories.validation import loads
from service import pipeline
from service.app import create_app
from service.config import Settings
from tests.conftest import store_url

SAMPLE = Path(__file__).resolve().parents[1] / "memories" / "samples" / "pr2_pick_and_place.json"
PR2 = "pr2_pick_and_place"
METHODS = ("GET", "POST", "PUT", "PATCH", "DELETE")


@pytest.fixture(scope="module", params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def store(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Store]:
    s: Store = open_store(store_url(request, request.param, tmp_path_factory.mktemp("spec")))
    pipeline.ingest_document(s, loads(SAMPLE.read_bytes()))
    yield s
    s.close()


@pytest.fixture(scope="module")
def c(store: Store) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(), store)) as client:
        yield client


def concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "x", path)


def template(path: str) -> re.Pattern[str]:
    return re.compile("^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(path)) + "$")


def test_every_undeclared_method_is_405_with_allow(c: TestClient) -> None:
    spec = c.app.openapi()
    checked = 0
    for path in spec["paths"]:
        # `/memories/import` is also `/memories/{memory_id}`: its GET is that memory's
        elsewhere = {m.upper() for other, o in spec["paths"].items() if template(other).match(path) for m in o}
        for method in (*METHODS, "TRACE"):
            if method in elsewhere:
                continue
            r = c.request(method, concrete(path), headers={"content-type": "application/json"}, content=b"{}")
            assert r.status_code == 405, (method, path, r.status_code)
            assert set(r.headers["allow"].split(", ")) == elsewhere, (method, path, r.headers.get("allow"))
            assert r.headers["content-type"].startswith("application/problem+json")
            checked += 1
    assert checked > 100


def test_esec_text_is_declared_and_answered(c: TestClient) -> None:
    content = c.app.openapi()["paths"]["/memories/{memory_id}/esec"]["get"]["responses"]["200"]["content"]
    assert {"application/json", "text/plain"} <= set(content)
    r = c.get(f"/memories/{PR2}/esec?format=text")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    assert c.get(f"/memories/{PR2}/esec").headers["content-type"].startswith("application/json")


def window_params(spec: dict) -> list[tuple[str, str, str]]:
    return [
        (path, p["name"], p["schema"]["pattern"])
        for path, ops in spec["paths"].items()
        for op in ops.values()
        for p in op.get("parameters", [])
        if p["name"] in ("during", "occurs")
    ]


@pytest.mark.parametrize("value", ["", " ", ",", "1", "1,", ",2", "a,b", "1,2,3", "1_0,20", "nan,1", "inf,2"])
def test_a_window_the_spec_refuses_the_server_refuses(c: TestClient, value: str) -> None:
    params = window_params(c.app.openapi())
    assert len(params) >= 16
    for path, name, pattern in params:
        assert not re.search(pattern, value), (path, name, value)
    for path in (f"/memories/{PR2}/actions", f"/memories/{PR2}/relations"):
        for name in ("during", "occurs"):
            r = c.get(path, params={name: value})
            assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == f"/query/{name}", (path, value)


@pytest.mark.parametrize("value", ["0,1e12", " 1 , 2 ", "2014-04-03T08:07:00Z,2014-04-03T08:09:00.5+00:00", ".5,1."])
def test_a_window_the_spec_takes_the_server_takes(c: TestClient, value: str) -> None:
    for _, _, pattern in window_params(c.app.openapi()):
        assert re.search(pattern, value)
    r = c.get(f"/memories/{PR2}/actions", params={"during": value})
    assert r.status_code == 200, r.text


@pytest.mark.parametrize("path", ["/analytics/errors", "/analytics/reasoning", "/analytics/summary"])
def test_analytics_refuse_the_empty_memory_the_spec_forbids(c: TestClient, path: str) -> None:
    param = next(p for p in c.app.openapi()["paths"][path]["get"]["parameters"] if p["name"] == "memory")
    assert param["schema"]["anyOf"][0]["items"]["minLength"] == 1
    r = c.get(path, params={"memory": ""})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"].startswith("/query/memory"), r.text
    assert c.get(path, params={"memory": PR2}).status_code == 200
    assert c.get(path).status_code == 200


def test_public_routes_ignore_an_invalid_token(store: Store) -> None:
    made, secret = tokens.create(store, "reader")
    try:
        with TestClient(create_app(Settings(), store)) as client:
            for header in ("Bearer rm_not_a_token", "Bearer ", "Basic abc", f"Bearer {secret}x"):
                r = client.get("/health", headers={"Authorization": header})
                assert r.status_code == 200 and r.json()["auth"] == "on", (header, r.text)
                assert client.get("/schema/memory-v1.json", headers={"Authorization": header}).status_code == 200
                assert client.get("/memories", headers={"Authorization": header}).status_code == 401
            assert client.get("/health", headers={"Authorization": f"Bearer {secret}"}).status_code == 200
            assert client.get("/memories", headers={"Authorization": f"Bearer {secret}"}).status_code == 200
    finally:
        tokens.revoke(store, made.id)
