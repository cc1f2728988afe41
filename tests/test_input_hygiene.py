"""Input hygiene on both backends: strict types, finite numbers, no NUL or lone surrogates,
addressable ids - each refused with a pointer, the store unchanged, the listing still working."""

from __future__ import annotations

import json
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


@pytest.fixture(params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    s = open_store(store_url(request, request.param, tmp_path))
    yield s
    s.close()


@pytest.fixture()
def c(store: Store) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(), store)) as client:
        yield client


def refused(r, pointer: str, status: int = 422) -> dict:  # noqa: ANN001
    assert r.status_code == status, r.text[:400]
    body = r.json()
    assert body["errors"] and pointer in [e["pointer"] for e in body["errors"]], body
    return body


def raw_post(c: TestClient, text: str, path: str = "/memories"):  # noqa: ANN201
    return c.post(path, content=text.encode("utf-8"), headers={"Content-Type": "application/json"})


def test_lone_surrogate_is_refused_and_the_listing_survives(c: TestClient) -> None:
    doc = memory_doc("s1")
    text = json.dumps(doc).replace('"test put-down"', '"bad \\udcff name"')
    body = refused(raw_post(c, text), "/memory/name")
    assert "surrogate" in body["errors"][0]["detail"]
    assert c.get("/memories").status_code == 200 and c.get("/memories").json()["total"] == 0
    paired = json.dumps(doc).replace('"test put-down"', '"cup \\ud83c\\udf75"')  # a real emoji is fine
    assert raw_post(c, paired).status_code == 201
    assert c.get("/memories").json()["items"][0]["name"] == "cup \U0001f375"


def test_nul_in_keys_and_values_is_refused(c: TestClient) -> None:
    doc = memory_doc("n1")
    doc["memory"]["meta"] = {"k\u0000ey": 1}
    refused(raw_post(c, json.dumps(doc)), "/memory/meta/k\u0000ey")
    doc["memory"]["meta"] = {"note": "a\u0000b"}
    refused(raw_post(c, json.dumps(doc)), "/memory/meta/note")
    assert c.get("/memories").json()["total"] == 0


def test_surrogates_in_query_bodies_are_refused(c: TestClient) -> None:
    r = raw_post(c, '{"find": {"actions": {"type": "\\ud800"}}}', "/query")
    refused(r, "/find/actions/type")


def test_booleans_are_not_numbers(c: TestClient) -> None:
    for where, change in (
        ("/memory/start", lambda d: d["memory"].update(start=True)),
        ("/poses/0/t", lambda d: d["poses"][0]["t"].__setitem__(0, True)),
        ("/events/0/time", lambda d: d["events"][0].update(time=False)),
        ("/objects/2/container", lambda d: d["objects"][2].update(container=1)),
    ):
        doc = memory_doc("b1")
        change(doc)
        refused(c.post("/memories", json=doc), where)
    assert c.get("/memories").json()["total"] == 0


def test_huge_and_non_finite_numbers(c: TestClient) -> None:
    digits = "9" * 400
    for field in ("t", "position"):
        doc = memory_doc("h1")
        text = json.dumps(doc)
        target = json.dumps(doc["poses"][0][field][0])
        text = text.replace(target, digits if field == "t" else f"[{digits}, 0, 0]", 1)
        assert raw_post(c, text).status_code == 422
    doc = memory_doc("h2")
    doc["geometry"] = [{"object": "cup", "t": [0.0], "centroid": [[0.0, 0.0, 0.0]]}]
    text = json.dumps(doc).replace("[[0.0, 0.0, 0.0]]", f"[[{digits}, 0.0, 0.0]]")
    assert raw_post(c, text).status_code == 422
    assert raw_post(c, json.dumps(memory_doc("h3")).replace('"start": 0.0', '"start": NaN', 1)).status_code == 422
    assert c.get("/memories").json()["total"] == 0


def test_nan_and_inf_query_parameters(c: TestClient) -> None:
    assert c.post("/memories", json=memory_doc("q1")).status_code == 201
    assert c.get("/memories/q1/pose?frame=base_link&at=nan").status_code == 422
    assert c.get("/memories/q1/pose?frame=base_link&at=inf").status_code == 422
    refused(c.get("/memories/q1/actions?during=nan,1"), "/query/during")
    refused(c.get("/memories/q1/actions?occurs=0,inf"), "/query/occurs")
    assert c.get("/memories?start_after=nan").status_code == 422
    assert (
        c.post(
            "/query",
            content=b'{"find": {"actions": {"during": [NaN, 1]}}}',
            headers={"Content-Type": "application/json"},
        ).status_code
        == 422
    )


@pytest.mark.parametrize("bad", [".", "..", "x" * 201, "a/b", "tab\there"])
def test_only_addressable_ids(c: TestClient, bad: str) -> None:
    doc = memory_doc(bad)
    refused(c.post("/memories", json=doc), "/memory/id")
    assert c.get("/memories").json()["total"] == 0


def test_addressable_ids_round_trip(c: TestClient) -> None:
    for good in ("x" * 200, "ü-ñ.1", "a b", "50%"):
        assert c.post("/memories", json=memory_doc(good)).status_code == 201, good
        r = c.get(f"/memories/{good.replace('%', '%25').replace(' ', '%20')}")
        assert r.status_code == 200 and r.json()["id"] == good
        assert c.delete(f"/memories/{good.replace('%', '%25').replace(' ', '%20')}").status_code == 204


def test_not_found_problems_have_errors(c: TestClient) -> None:
    for r in (
        c.get("/memories/nope"),
        c.get("/memories/nope/events"),
        c.get("/nope"),
        c.post("/query", json={"memory": "nope", "find": {"actions": {}}}),
    ):
        assert r.status_code == 404 and r.json()["errors"], r.text
