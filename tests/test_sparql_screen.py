"""The SPARQL screen on rdflib's parse and algebra, the worker shut off the network, and deep
nesting refused before parsing: on both stores, with a canary HTTP server that must hear
nothing, however `SERVICE` or a foreign IRI is spelled."""

from __future__ import annotations

import http.server
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from memories.query import sparql, sparql_screen
from memories.store import open_store
from memories.store.base import Store
from service import pipeline
from service.app import create_app
from service.config import Settings
from service.state import close_sparql
from tests.conftest import store_url
from tests.factories import memory_doc

REPO = Path(__file__).resolve().parents[1]


class Canary(http.server.BaseHTTPRequestHandler):
    heard: list[str] = []

    def do_GET(self) -> None:  # noqa: N802
        Canary.heard.append(self.path)
        body = b'{"head":{"vars":["x"]},"results":{"bindings":[{"x":{"type":"literal","value":"leak"}}]}}'
        self.send_response(200)
        self.send_header("Content-Type", "application/sparql-results+json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    do_POST = do_GET  # noqa: N815

    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture(scope="module")
def canary() -> Iterator[str]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Canary)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}/x"
    server.shutdown()
    assert Canary.heard == [], "the server made an outbound request"


@pytest.fixture(scope="module", params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def store(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Store]:
    s = open_store(store_url(request, request.param, tmp_path_factory.mktemp("screen")))
    pipeline.ingest_document(s, memory_doc("m1"))
    yield s
    s.close()


@pytest.fixture(scope="module")
def client(store: Store) -> Iterator[TestClient]:
    app = create_app(Settings(sparql_timeout=5.0, sparql_workers=1), store)
    with TestClient(app) as c:
        yield c
    close_sparql(app)


def refused(client: TestClient, query: str) -> dict:
    r = client.post("/sparql", json={"memory": "m1", "query": query})
    assert r.status_code == 400, (query, r.status_code, r.text[:300])
    body = r.json()
    assert body["errors"][0]["pointer"] == "/query"
    return body


def worker_pids(client: TestClient) -> list[int | None]:
    return [w.pid for w in client.app.state.sparql_pool.workers]


def alive(client: TestClient) -> None:
    r = client.post("/sparql", json={"memory": "m1", "query": "ASK { ?s ?p ?o }"})
    assert r.status_code == 200 and r.json()["boolean"] is True, r.text


SERVICES = [
    # the probe's: `\#` is an escaped local-name character, not a comment
    "PREFIX ex: <http://e/> SELECT ?x WHERE {{ OPTIONAL {{ ?s ?p ex:a\\# }} SERVICE <{u}> {{ ?x ?y ?z }} }}",
    "PREFIX ex: <http://e/> SELECT ?x WHERE {{ ?s ?p ex:a\\#b . SERVICE <{u}> {{ ?x ?y ?z }} }}",
    "PREFIX ex: <http://e/> SELECT ?x WHERE {{ ?s ?p ex:a\\%b . SERVICE <{u}> {{ ?x ?y ?z }} }}",
    "SELECT * WHERE {{ ?s ?p 'it''s \\' # not a comment' . SERVICE <{u}> {{ ?x ?y ?z }} }}",
    'SELECT * WHERE {{ ?s ?p """a " "" # \\""" . SERVICE <{u}> {{ ?x ?y ?z }} }}',
    "SELECT * WHERE {{ SeRvIcE <{u}> {{ ?x ?y ?z }} }}",
    "SELECT * WHERE {{ service silent <{u}> {{ ?x ?y ?z }} }}",
    "SELECT * WHERE {{ \\u0053ERVICE <{u}> {{ ?x ?y ?z }} }}",
    "SELECT * WHERE {{ SERVICE\t#c\n<{u}>{{?x ?y ?z}} }}",
    "SELECT * WHERE {{ FILTER EXISTS {{ SERVICE <{u}> {{ ?x ?y ?z }} }} }}",
    "SELECT * WHERE {{ ?a ?b ?c MINUS {{ SERVICE <{u}> {{ ?x ?y ?z }} }} }}",
    "SELECT * WHERE {{ {{ SELECT * WHERE {{ SERVICE <{u}> {{ ?x ?y ?z }} }} }} }}",
    "SELECT * WHERE {{ BIND(<{u}> AS ?e) SERVICE ?e {{ ?x ?y ?z }} }}",
    "PREFIX r: <{u}> SELECT * WHERE {{ SERVICE r: {{ ?x ?y ?z }} }}",
    "BASE <{u}> SELECT * WHERE {{ SERVICE <> {{ ?x ?y ?z }} }}",
    "ASK {{ SERVICE <{u}> {{ ?x ?y ?z }} }}",
    "SELECT * WHERE {{ ?s ?p ?o }} VALUES ?o {{ 1 }} # SERVICE in a comment is fine\n",
]


@pytest.mark.parametrize("template", SERVICES)
def test_service_however_spelled_never_reaches_the_canary(client: TestClient, canary: str, template: str) -> None:
    query = template.format(u=canary)
    if "in a comment is fine" in template:
        r = client.post("/sparql", json={"memory": "m1", "query": query})
        assert r.status_code == 200, r.text
    else:
        refused(client, query)
    assert Canary.heard == []


@pytest.mark.parametrize(
    "query",
    [
        "SELECT * FROM <file:///etc/passwd> WHERE { ?s ?p ?o }",
        "SELECT * WHERE { <\\u0066ile:///etc/passwd> ?p ?o }",
        "PREFIX f: <file:///etc/> SELECT * WHERE { f:passwd ?p ?o }",
        "BASE <file:///etc/> SELECT * WHERE { <passwd> ?p ?o }",
        "SELECT * WHERE { ?s ?p '1'^^<ftp://x/t> }",
        "SELECT * WHERE { BIND(IRI('x') AS ?i) ?s <gopher://x/p> ?o }",
    ],
)
def test_foreign_iri_schemes_are_refused(client: TestClient, query: str) -> None:
    assert "not allowed" in refused(client, query)["detail"]


@pytest.mark.parametrize(
    "query",
    [
        "SELECT ?service WHERE { ?service ?p ?o } LIMIT 1",
        "PREFIX ex: <http://e/> SELECT * WHERE { ?s ?p ex:service } LIMIT 1",
        "SELECT * WHERE { ?s ?p 'SERVICE <http://127.0.0.1/> { }' } LIMIT 1",
        "PREFIX ex: <http://e/> SELECT * WHERE { ?s ?p ex:a\\#b } LIMIT 1",
        "SELECT * WHERE { ?s ?p ?o FILTER(?o != <urn:x:file:y>) } LIMIT 1",
    ],
)
def test_keywords_in_names_and_strings_are_not_refused(client: TestClient, query: str) -> None:
    r = client.post("/sparql", json={"memory": "m1", "query": query})
    assert r.status_code == 200, r.text


@pytest.mark.parametrize(
    "query",
    [
        "SELECT * WHERE " + "{" * 10_000 + "?s ?p ?o" + "}" * 10_000,
        "SELECT * WHERE { FILTER(" + "(" * 10_000 + "1" + ")" * 10_000 + ") }",
        "SELECT * WHERE { ?s ?p " + "[ ?q " * 10_000 + "1" + " ]" * 10_000 + " }",
        # a closing bracket in a string lowers a plain count: the parser's own bound holds
        "SELECT * WHERE " + '{ ?s ?p "}" . ' * 3_000 + "}" * 3_000,
        "SELECT * WHERE { FILTER EXISTS " + "{ FILTER EXISTS " * 2_000 + "{ }" + " }" * 2_001,
    ],
    ids=["braces", "parentheses", "blank-nodes", "strings-hide-levels", "exists"],
)
def test_deep_nesting_is_400_and_the_worker_lives(client: TestClient, query: str) -> None:
    alive(client)
    before = worker_pids(client)
    body = refused(client, query)
    assert "nest" in body["detail"]
    assert worker_pids(client) == before, "the worker was not replaced"
    alive(client)


def test_moderate_nesting_still_answers(client: TestClient) -> None:
    depth = sparql_screen.MAX_NESTING - 4
    query = "SELECT * WHERE " + "{" * depth + "?s ?p ?o" + "}" * depth + " LIMIT 1"
    r = client.post("/sparql", json={"memory": "m1", "query": query})
    assert r.status_code == 200 and len(r.json()["results"]["bindings"]) == 1, r.text


def test_updates_and_other_forms_are_refused_on_the_parse() -> None:
    for query in ("INSERT DATA { <http://a> <http://b> <http://c> }", "LOAD <http://a/>", "CLEAR ALL"):
        with pytest.raises(sparql.SparqlRefused, match="update"):
            sparql.screen(query)
    for query in ("CONSTRUCT WHERE { ?s ?p ?o }", "DESCRIBE <http://a>"):
        with pytest.raises(sparql.SparqlRefused, match="not supported"):
            sparql.screen(query)
    with pytest.raises(sparql.SparqlSyntaxError):
        sparql.screen("SELECT * WHERE { ?s ?p }")
    assert sparql.screen("ASK { ?s rdf:type owl:Class }") == "ASK"


SANDBOXED = """
import sys
from memories.query import sandbox
sandbox.confine()
import pyoxigraph as ox
try:
    list(ox.Store().query("SELECT * WHERE {{ SERVICE <{u}> {{ ?x ?y ?z }} }}"))
except OSError as exc:
    print(type(exc).__name__)
"""


def test_a_confined_worker_cannot_call_out_even_unscreened(canary: str) -> None:
    """The floor under the screen: oxigraph given SERVICE directly, after `confine`, sends nothing."""
    code = SANDBOXED.format(u=canary)
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "PermissionError"
    assert Canary.heard == []


def test_workers_are_confined(client: TestClient) -> None:
    alive(client)
    pid = worker_pids(client)[0]
    status = Path(f"/proc/{pid}/status").read_text()
    assert "Seccomp:\t2" in status, "the worker runs under a seccomp filter"
