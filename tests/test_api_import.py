"""Importing legacy KnowRob logs over REST and the CLI: counts survive, re-import conflicts."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
import rdflib
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from tests.knowrob import KR, LOGS, need

CRAM = LOGS / "robots" / "cram" / "pick-and-place" / "cram_log.owl"


def raw_failure_counts(path: Path) -> Counter:
    """Failure types counted straight from the OWL: objects of knowrob:eventFailure, by rdf:type."""
    g = rdflib.Graph().parse(path, format="xml")
    counts: Counter = Counter()
    for failure in set(g.objects(None, KR.eventFailure)):
        for t in g.objects(failure, rdflib.RDF.type):
            name = str(t).rsplit("#", 1)[-1]
            if name.lower() != "namedindividual":
                counts[name] += 1
    return counts


@pytest.fixture()
def client(tmp_path):
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as c:
        yield c


def test_cram_log_import_over_rest(client):
    body = need(CRAM).read_bytes()
    r = client.post("/memories/import?format=knowrob-owl", content=body)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    failures = client.get(f"/memories/{mid}/failures?limit=10000").json()["items"]
    assert Counter(f["type"] for f in failures) == raw_failure_counts(CRAM)
    g = rdflib.Graph().parse(CRAM, format="xml")
    assert client.get(f"/memories/{mid}").json()["counts"]["actions"] == len(set(g.subjects(KR.endTime, None)))
    again = client.post("/memories/import?format=knowrob-owl", content=body)
    assert again.status_code == 409
    assert client.post("/memories/import?format=knowrob-owl&replace=true", content=body).status_code == 201


def test_unknown_format_and_garbage(client):
    r = client.post("/memories/import?format=prolog", content=b"x")
    assert r.status_code == 400 and r.json()["errors"][0]["pointer"] == ""
    r = client.post("/memories/import?format=knowrob-owl", content=b"<rdf:RDF this is not xml")
    assert 400 <= r.status_code < 500, r.text
    assert client.get("/memories").json()["total"] == 0


def test_cli_loads_owl_files(tmp_path):
    need(CRAM)
    result = CliRunner().invoke(cli, ["load", str(CRAM), "--store", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output
    assert SQLiteStore(tmp_path / "s").memory_ids()


def test_raw_upload_is_named_by_filename_and_broken_logs_are_422(client):
    body = need(CRAM).read_bytes()
    r = client.post("/memories/import?format=knowrob-owl&filename=pick_and_place.owl", content=body)
    assert r.status_code == 201, r.text
    assert client.get(f"/memories/{r.json()['id']}").json()["name"] == "pick_and_place"
    broken = body.replace(b"timepoint_1396", b"timepoint_x1396", 1)
    r = client.post("/memories/import?format=knowrob-owl", content=broken)
    assert 400 <= r.status_code < 500, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
