"""SPARQL's own queue: with every worker busy and the queue full, one more query is a 429 with
`Retry-After`, and the rest of the service (`/health`, listings) answers while SPARQL is
saturated - in process on both stores, and over HTTP. No timing is asserted: the order of
answers is (the saturating queries are still running when the others have answered)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from memories.query import sparql
from memories.store import open_store
from memories.store.base import Store
from service.app import create_app
from service.config import Settings
from service.state import close_sparql
from tests.conftest import store_url
from tests.factories import memory_doc
from tests.test_accept_security import serving

#: a four-way cross product of every triple: runs until the time limit stops it
RUNAWAY = "SELECT (COUNT(*) AS ?n) WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l }"
WORKERS, QUEUE = 1, 1


@pytest.fixture(params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    s = open_store(store_url(request, request.param, tmp_path))
    yield s
    s.close()


def saturate(post: Callable[[], Any], others: Callable[[], list[int]], n: int = 6) -> tuple[list[Any], list[int]]:
    """Send `n` runaway queries at once; once the pool is full, call `others` (the rest of the
    service) and note whether every runaway query was still unanswered then."""
    with ThreadPoolExecutor(n) as ex:
        futures: list[Future] = [ex.submit(post) for _ in range(n)]
        answered_first = others()
        still_running = sum(not f.done() for f in futures)
        answers = [f.result() for f in futures]
    assert still_running >= 1, "the other routes answered while SPARQL was still busy"
    return answers, answered_first


def wait_until_full(pool: sparql.SparqlPool) -> None:
    done = threading.Event()
    while pool.admitted_now < pool.capacity and not done.wait(0.05):
        pass


def test_a_full_queue_is_429_and_the_service_answers_meanwhile(store: Store) -> None:
    app = create_app(Settings(sparql_workers=WORKERS, sparql_queue=QUEUE, sparql_timeout=4.0), store)
    try:
        with TestClient(app) as c:
            assert c.post("/memories", json=memory_doc("m1")).status_code == 201
            warm = c.post("/sparql", json={"memory": "m1", "query": "ASK { ?s ?p ?o }"})
            assert warm.status_code == 200
            pool = app.state.sparql_pool
            assert pool.capacity == WORKERS + QUEUE

            def post() -> httpx.Response:
                return c.post("/sparql", json={"memory": "m1", "query": RUNAWAY})

            def others() -> list[int]:
                wait_until_full(pool)
                return [c.get("/health").status_code, c.get("/memories").status_code]

            answers, answered = saturate(post, others)
        assert answered == [200, 200]
        statuses = sorted(r.status_code for r in answers)
        assert statuses.count(429) >= len(answers) - pool.capacity, statuses
        busy = next(r for r in answers if r.status_code == 429)
        assert int(busy.headers["retry-after"]) >= 1
        assert busy.json()["title"] == "SPARQL busy"
        assert set(statuses) <= {422, 429}  # the admitted ones ran into the time limit
        assert pool.admitted_now == 0
    finally:
        close_sparql(app)


def test_waiting_for_a_worker_is_bounded_by_the_time_limit() -> None:
    pool = sparql.SparqlPool(1, 4)
    try:
        with pool.worker(), pytest.raises(sparql.SparqlBusy, match="no SPARQL worker was free"):
            with pool.worker(0.2):
                pass
        with pool.admitted(1.0):
            assert pool.admitted_now == 1
        assert pool.admitted_now == 0
    finally:
        pool.close()


def test_over_http_health_answers_while_sparql_is_saturated(tmp_path: Path) -> None:
    env = {"sparql_workers": str(WORKERS), "sparql_queue": str(QUEUE), "sparql_timeout": "5"}
    with serving(tmp_path / "store", **env) as live, live.client() as c:
        assert c.post("/memories", json=memory_doc("m1")).status_code == 201
        assert c.post("/sparql", json={"memory": "m1", "query": "ASK { ?s ?p ?o }"}).status_code == 200

        def post() -> httpx.Response:
            with live.client() as own:
                return own.post("/sparql", json={"memory": "m1", "query": RUNAWAY})

        def others() -> list[int]:
            with live.client() as own:
                statuses = []
                # the first 429 proves the pool is full; /health then answers while it stays full
                while own.post("/sparql", json={"memory": "m1", "query": RUNAWAY}).status_code != 429:
                    pass
                statuses.append(own.get("/health").status_code)
                statuses.append(own.get("/memories").status_code)
                return statuses

        answers, answered = saturate(post, others, n=8)
    assert answered == [200, 200]
    assert any(r.status_code == 429 and r.headers.get("retry-after") for r in answers)
