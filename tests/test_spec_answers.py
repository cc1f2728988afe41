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
from jsonschema import Draft202012Validator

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


# ------------------------------------------------------------------ refusals the spec states
def body_schema(spec: dict, path: str) -> dict:
    return spec["paths"][path]["post"]["requestBody"]["content"]["application/json"]["schema"]


def param_schema(spec: dict, path: str, name: str) -> dict:
    return next(p["schema"] for p in spec["paths"][path]["get"]["parameters"] if p["name"] == name)


def valid(schema: dict, instance: object) -> bool:
    return Draft202012Validator(schema).is_valid(instance)


@pytest.fixture(scope="module")
def bounded(store: Store) -> Iterator[TestClient]:
    """A service configured tighter than the defaults: its spec declares the configured bounds."""
    settings = Settings(max_rate=50, max_rows=500, max_query_ids=3, max_esec_columns=40)
    with TestClient(create_app(settings, store)) as client:
        yield client


def test_the_rate_maximum_is_the_configured_one(c: TestClient, bounded: TestClient) -> None:
    for client, most in ((bounded, 50), (c, Settings().max_rate)):  # one spec per service, never shared
        spec = client.app.openapi()
        assert param_schema(spec, "/memories/{memory_id}/trajectory", "rate")["maximum"] == most
        trajectory = body_schema(spec, "/query")["properties"]["trajectory"]["anyOf"][0]
        assert trajectory["properties"]["rate"]["maximum"] == most
        assert "x-settings" not in str(spec)
    url = f"/memories/{PR2}/trajectory"
    assert bounded.get(url, params={"frame": "base_link", "rate": 50}).status_code == 200
    r = bounded.get(url, params={"frame": "base_link", "rate": 50.5})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/query/rate", r.text
    query = {"memory": PR2, "find": {"actions": {}}, "trajectory": {"frame": "base_link", "rate": 50}}
    schema = body_schema(bounded.app.openapi(), "/query")
    assert valid(schema, query) and bounded.post("/query", json=query).status_code == 200
    query["trajectory"]["rate"] = 51
    assert not valid(schema, query)
    r = bounded.post("/query", json=query)
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/trajectory/rate", r.text


def test_the_row_limit_maximum_is_the_configured_one(bounded: TestClient) -> None:
    schema = body_schema(bounded.app.openapi(), "/query")
    assert schema["properties"]["limit"]["maximum"] == 500
    assert schema["properties"]["limit"]["default"] == 500  # the default the server then applies
    r = bounded.post("/query", json={"memory": PR2, "find": {"events": {}}})
    assert r.status_code == 200, r.text
    query = {"memory": PR2, "find": {"actions": {}}, "limit": 500}
    assert valid(schema, query) and bounded.post("/query", json=query).status_code == 200
    query["limit"] = 501
    assert not valid(schema, query)
    r = bounded.post("/query", json=query)
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/limit", r.text


FIND = {"memory": PR2, "find": {"actions": {}}}


@pytest.mark.parametrize(
    ("query", "pointer"),
    [
        ({**FIND, "pose": {"frame": "base_link"}}, "/pose"),  # `pose` needs `at`
        ({**FIND, "pose": {"frame": "base_link"}, "at": None}, "/pose"),
        ({**FIND, "pose": {}, "at": "start"}, "/pose"),  # exactly one of `frame` and `participants`
        ({**FIND, "pose": {"frame": None, "participants": None}, "at": "start"}, "/pose"),
        ({**FIND, "pose": {"frame": "base_link", "participants": "*"}, "at": "start"}, "/pose"),
        ({**FIND, "group_by": "type"}, "/group_by"),  # `group_by` needs `aggregate`
        ({**FIND, "group_by": "type", "aggregate": None}, "/group_by"),
        ({"find": {}}, "/find"),  # at least one kind of thing to find
    ],
)
def test_a_query_the_spec_refuses_the_server_refuses(c: TestClient, query: dict, pointer: str) -> None:
    assert not valid(body_schema(c.app.openapi(), "/query"), query)
    r = c.post("/query", json=query)
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == pointer, r.text


@pytest.mark.parametrize(
    "query",
    [
        {**FIND, "pose": {"frame": "base_link"}, "at": "start"},
        {**FIND, "pose": {"participants": "*"}, "at": "end"},
        {**FIND, "pose": None, "at": None},
        {**FIND, "group_by": "type", "aggregate": "count"},
        {**FIND, "group_by": None},
        {"find": {"events": None}},
    ],
)
def test_a_query_the_spec_takes_the_server_takes(c: TestClient, query: dict) -> None:
    assert valid(body_schema(c.app.openapi(), "/query"), query)
    assert c.post("/query", json=query).status_code == 200


def stored_chain(c: TestClient) -> dict:
    return c.get(f"/memories/{PR2}/esec").json()["items"][0]["esec"]


def test_an_inline_esec_the_spec_refuses_the_server_refuses(c: TestClient) -> None:
    chain = stored_chain(c)
    schema = body_schema(c.app.openapi(), "/esec/similarity")
    blocks = {k: v for k, v in chain.items() if k in ("touching", "static", "dynamic")}
    assert blocks
    unknown = {**chain, next(iter(blocks)): [["Zz"] * len(chain["times"])] * len(chain["rows"])}
    refused = [
        {},
        {"rows": chain["rows"]},
        {"rows": chain["rows"], "times": chain["times"]},  # no block
        {**chain, "rows": [["H"] for _ in chain["rows"]]},  # a role pair of one
        {**chain, "times": ["0"] * len(chain["times"])},
        unknown,
    ]
    for inline in refused:
        body = {"a": inline, "b": PR2}
        assert not valid(schema, body), inline
        r = c.post("/esec/similarity", json=body)
        assert r.status_code == 422 and r.json()["errors"][0]["pointer"].startswith("/a"), (inline, r.text)
    body = {"a": chain, "b": PR2}
    assert valid(schema, body)
    r = c.post("/esec/similarity", json=body)
    assert r.status_code == 200, r.text


def test_esec_counts_are_the_configured_ones(bounded: TestClient) -> None:
    spec = bounded.app.openapi()
    chain = stored_chain(bounded)
    inline = body_schema(spec, "/esec/similarity")["properties"]["a"]["oneOf"][2]
    assert inline["properties"]["times"]["maxItems"] == 40
    for path in ("/esec/cluster", "/esec/classify"):
        assert body_schema(spec, path)["properties"]["memories"]["maxItems"] == 3
    body = {"memories": [PR2] * 4, "epsilon": 10}
    assert not valid(body_schema(spec, "/esec/cluster"), body)
    r = bounded.post("/esec/cluster", json=body)
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/memories", r.text
    body["memories"] = [PR2] * 3
    assert valid(body_schema(spec, "/esec/cluster"), body)
    assert bounded.post("/esec/cluster", json=body).status_code == 200
    long = {**chain, "times": [float(t) for t in range(41)]}
    assert not valid(body_schema(spec, "/esec/similarity"), {"a": long, "b": PR2})
    r = bounded.post("/esec/similarity", json={"a": long, "b": PR2})
    assert r.status_code == 422 and r.json()["title"] == "ESEC too long", r.text


@pytest.mark.parametrize("what", ["events", "situations", "motions", "activities", "reasoning", "annotations"])
def test_nested_is_declared_on_actions_alone(c: TestClient, what: str) -> None:
    spec = c.app.openapi()
    assert "nested" in {p["name"] for p in spec["paths"]["/memories/{memory_id}/actions"]["get"]["parameters"]}
    assert "nested" not in {p["name"] for p in spec["paths"][f"/memories/{{memory_id}}/{what}"]["get"]["parameters"]}
    r = c.get(f"/memories/{PR2}/{what}", params={"nested": "all"})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == "/query/nested", r.text
    assert c.get(f"/memories/{PR2}/{what}").status_code == 200
    assert c.get(f"/memories/{PR2}/actions", params={"nested": "all"}).status_code == 200
