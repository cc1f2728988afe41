"""Importing legacy KnowRob logs over REST and the CLI: counts survive, re-import conflicts."""

from __future__ import annotations

import json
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
    r = client.post(
        "/memories/import?format=knowrob-owl", headers={"Content-Type": "application/octet-stream"}, content=body
    )
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    failures = client.get(f"/memories/{mid}/failures?limit=10000").json()["items"]
    assert Counter(f["type"] for f in failures) == raw_failure_counts(CRAM)
    g = rdflib.Graph().parse(CRAM, format="xml")
    assert client.get(f"/memories/{mid}").json()["counts"]["actions"] == len(set(g.subjects(KR.endTime, None)))
    again = client.post(
        "/memories/import?format=knowrob-owl", headers={"Content-Type": "application/octet-stream"}, content=body
    )
    assert again.status_code == 409
    assert (
        client.post(
            "/memories/import?format=knowrob-owl&replace=true",
            headers={"Content-Type": "application/octet-stream"},
            content=body,
        ).status_code
        == 201
    )


def test_unknown_format_and_garbage(client):
    r = client.post(
        "/memories/import?format=prolog", headers={"Content-Type": "application/octet-stream"}, content=b"x"
    )
    assert r.status_code == 400 and r.json()["errors"][0]["pointer"] == "/query/format"
    r = client.post(
        "/memories/import?format=knowrob-owl",
        headers={"Content-Type": "application/octet-stream"},
        content=b"<rdf:RDF this is not xml",
    )
    assert 400 <= r.status_code < 500, r.text
    assert client.get("/memories").json()["total"] == 0


def test_cli_loads_owl_files(tmp_path):
    need(CRAM)
    result = CliRunner().invoke(cli, ["load", str(CRAM), "--store", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output
    assert SQLiteStore(tmp_path / "s").memory_ids()


def test_raw_upload_is_named_by_filename_and_broken_logs_are_422(client):
    body = need(CRAM).read_bytes()
    r = client.post(
        "/memories/import?format=knowrob-owl&filename=pick_and_place.owl",
        headers={"Content-Type": "application/octet-stream"},
        content=body,
    )
    assert r.status_code == 201, r.text
    assert client.get(f"/memories/{r.json()['id']}").json()["name"] == "pick_and_place"
    broken = body.replace(b"timepoint_1396", b"timepoint_x1396", 1)
    r = client.post(
        "/memories/import?format=knowrob-owl", headers={"Content-Type": "application/octet-stream"}, content=broken
    )
    assert 400 <= r.status_code < 500, r.text
    assert r.headers["content-type"].startswith("application/problem+json")


def _bag_during(tmp_path: Path, start: float) -> Path:
    from tests.bags import Tf, tf_bag

    msgs = [
        (round((start + 0.5 * k) * 1e9), [Tf(start + 0.5 * k, "map", "base_link", (0.1 * k, 0, 0), (0, 0, 0, 1))])
        for k in range(20)
    ]
    return tf_bag(tmp_path / "pr2_tf", "ros1", msgs)


def test_owl_log_with_its_bag_is_one_memory_over_multipart_and_cli(client, tmp_path):
    owl = need(CRAM).read_bytes()
    r = client.post(
        "/memories/import?format=knowrob-owl&filename=cram.owl",
        headers={"Content-Type": "application/octet-stream"},
        content=owl,
    )
    start = client.get(f"/memories/{r.json()['id']}").json()["start"]
    bag = _bag_during(tmp_path, start)
    r = client.post("/memories/import", files=[("log", ("cram_log.owl", owl)), ("tf", (bag.name, bag.read_bytes()))])
    assert r.status_code == 201, r.text
    head = client.get(f"/memories/{r.json()['id']}").json()
    assert head["counts"]["actions"] > 0 and head["frames"] == ["base_link"]
    assert head["meta"]["source"] == "knowrob-owl+rosbag" and head["meta"]["pose_source"]["bag"]["messages"] == 20
    pose = client.get(f"/memories/{head['id']}/pose", params={"frame": "base_link", "at": start + 1.0})
    assert pose.json()["position"] == pytest.approx([0.2, 0, 0])
    store = tmp_path / "cli"
    out = CliRunner().invoke(cli, ["load", str(CRAM), str(bag), "--store", str(store), "--json"])
    assert out.exit_code == 0, out.output
    (result,) = json.loads(out.stdout)
    assert result["id"] == head["id"]  # the same bytes, the same memory, whichever way in
    garbage = client.post("/memories/import", files=[("log", ("cram_log.owl", owl)), ("x", ("notes.txt", b"hello"))])
    assert garbage.status_code == 422 and garbage.json()["errors"][0]["pointer"] == "/notes.txt"


def test_owl_log_with_a_tf_dump(client, shared_data):
    tf = need(shared_data / "knowrob_tf" / "NEEM_1" / "tf" / "roslog" / "tf.bson").read_bytes()
    owl = need(CRAM).read_bytes()
    # a 2014 log and a 2024 dump never meet in time: stored only when asked (tests/test_import_clocks.py)
    r = client.post(
        "/memories/import",
        params={"allow_disjoint": True},
        files=[("a", ("cram_log.owl", owl)), ("b", ("tf.bson", tf))],
    )
    assert r.status_code == 201, r.text
    head = client.get(f"/memories/{r.json()['id']}").json()
    assert head["counts"]["actions"] > 0 and "SK_GenesisRightHand" in head["frames"]
    assert "9.8 years apart" in head["meta"]["clock_warnings"][0]


def test_html_and_garbage_are_never_stored(client):
    r = client.post(
        "/memories/import?format=knowrob-owl",
        headers={"Content-Type": "application/octet-stream"},
        content=b"<!DOCTYPE html><html><body>x</body></html>",
    )
    assert r.status_code == 422 and "b'" not in r.json()["detail"]
    r = client.post(
        "/memories/import?format=knowrob-owl",
        headers={"Content-Type": "application/octet-stream"},
        content=b"\x00\x01\x02 garbage",
    )
    assert r.status_code == 422 and "not RDF/XML" in r.json()["detail"] and "b'" not in r.json()["detail"]
    assert client.get("/memories").json()["total"] == 0


def test_owl_sent_to_the_upload_route_points_to_import(client):
    json_type = {"Content-Type": "application/json"}
    r = client.post("/memories", headers=json_type, content=need(CRAM).read_bytes()[:5000])
    assert r.status_code == 422 and "/memories/import" in r.json()["detail"]
