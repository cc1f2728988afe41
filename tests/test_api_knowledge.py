"""Consistency over REST, derived items stored at upload, re-derivation and RDF export."""

from __future__ import annotations

import pytest
import rdflib
from fastapi.testclient import TestClient

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from tests.factories import memory_doc


@pytest.fixture()
def setup(tmp_path):
    store = SQLiteStore(tmp_path)
    with TestClient(create_app(Settings(), store)) as c:
        assert c.post("/memories", json=memory_doc()).status_code == 201
        yield c, store


def test_derived_items_are_stored_at_upload(setup):
    client, _ = setup
    counts = client.get("/memories/mem-1").json()["counts"]
    assert counts["situations"] >= 2  # gripper-cup and cup-table contact situations
    situations = client.get("/memories/mem-1/situations").json()["items"]
    assert all(s["rule"] and s["evidence"] for s in situations)
    starters = {s["starter"] for s in situations}
    assert "ev1" in starters  # gripper touches the cup at t=2


def test_rederive_reproduces_counts(setup):
    client, _ = setup
    before = client.get("/memories/mem-1").json()["counts"]
    r = client.post("/memories/mem-1/derive")
    assert r.status_code == 200
    after = client.get("/memories/mem-1").json()["counts"]
    assert {k: after[k] for k in r.json()["counts"]} == r.json()["counts"]
    assert after["situations"] == before["situations"]


def test_consistent_memory(setup):
    client, _ = setup
    report = client.get("/memories/mem-1/consistency").json()
    assert report["consistent"] is True, report
    assert report["problems"] == []


def test_stopper_before_starter_is_reported_with_individuals(setup):
    client, store = setup
    derived = store.derived("mem-1")
    bad = dict(derived["situations"][0])
    bad["id"] = "broken_situation"
    bad["starter"], bad["stopper"] = "ev3", "ev2"  # ev2 (t=3) precedes ev3 (t=8)
    bad["events"] = ["ev3", "ev2"]
    store.replace_derived("mem-1", {"situations": [bad]})
    report = client.get("/memories/mem-1/consistency").json()
    assert report["consistent"] is False
    individuals = {i for p in report["problems"] for i in p["individuals"]}
    assert {"broken_situation", "ev2", "ev3"} <= individuals


def test_turtle_and_rdfxml_export_parse(setup):
    client, _ = setup
    for fmt, parser in (("turtle", "turtle"), ("rdfxml", "xml")):
        r = client.get(f"/memories/mem-1/export?format={fmt}")
        assert r.status_code == 200
        g = rdflib.Graph().parse(data=r.text, format=parser)
        subjects = {str(s) for s in g.subjects()}
        assert any(s.endswith("#ev1") for s in subjects)
        assert any(s.endswith("#a3") for s in subjects)
