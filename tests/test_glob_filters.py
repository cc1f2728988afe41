"""Glob filters (`task`, `goal`) on REST listings and in the JSON query: the same answers as
fnmatch on every small pattern, no quadratic path on `[` or `*` runs, and patterns longer than
`glob.MAX_PATTERN` refused (422 with a pointer) on both stores."""

from __future__ import annotations

import fnmatch
import itertools
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from memories.query import glob
from memories.store import open_store
from memories.store.base import Store
from memories.validation import loads
from service import pipeline
from service.app import create_app
from service.config import Settings
from tests.conftest import store_url

SAMPLE = Path(__file__).resolve().parents[1] / "memories" / "samples" / "pr2_pick_and_place.json"
PR2 = "pr2_pick_and_place"
ALPHABET = "ab*?[]!-"


def test_same_answers_as_fnmatch_on_every_short_pattern() -> None:
    texts = ["".join(t) for n in range(5) for t in itertools.product("ab[]!-*", repeat=n)][:3000]
    patterns = ["".join(p) for n in range(5) for p in itertools.product(ALPHABET, repeat=n)]
    for pattern in patterns:
        for text in texts[::7]:
            assert glob.matches(text, pattern) == fnmatch.fnmatchcase(text, pattern), (text, pattern)


def test_tokens_read_an_unclosed_bracket_run_once() -> None:
    toks = glob.tokens("[" * 20_000)
    assert toks == ("[",) * 20_000
    assert glob.matches("[" * 20_000, "[" * 20_000) and not glob.matches("[" * 19_999, "[" * 20_000)
    assert glob.matches("a" * 5_000, "*a" * 100) and not glob.matches("a" * 5_000, "*a" * 100 + "b")


@pytest.fixture(scope="module", params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def client(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    store: Store = open_store(store_url(request, request.param, tmp_path_factory.mktemp("glob")))
    pipeline.ingest_document(store, loads(SAMPLE.read_bytes()))
    with TestClient(create_app(Settings(), store)) as c:
        yield c
    store.close()


def test_globs_still_select(client: TestClient) -> None:
    every = client.get(f"/memories/{PR2}/actions?limit=1000").json()
    tasks = [a for a in every["items"] if a.get("task")]
    assert tasks, "the sample has actions with a task context"
    picked = client.get(f"/memories/{PR2}/actions?task=*pick-and*&limit=1000").json()
    assert picked["total"] == sum("pick-and" in a["task"].lower() for a in tasks) > 0
    q = client.post("/query", json={"memory": PR2, "find": {"actions": {"task": "REPLACEABLE-*-PLACE"}}})
    assert q.status_code == 200 and q.json()["total"] == picked["total"]


@pytest.mark.parametrize("field", ["task", "goal"])
@pytest.mark.parametrize("pattern", ["[" * 21_000, "*" * 300, "[!" * 200, "a" * (glob.MAX_PATTERN + 1)])
def test_long_patterns_are_422(client: TestClient, field: str, pattern: str) -> None:
    r = client.get(f"/memories/{PR2}/actions", params={field: pattern})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == f"/query/{field}", r.text[:300]
    r = client.post("/query", json={"memory": PR2, "find": {"actions": {field: pattern}}})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == f"/find/actions/{field}", r.text[:300]
    r = client.post("/query", json={"memory": PR2, "find": {"failures": {field: pattern}}})
    assert r.status_code == 422 and r.json()["errors"][0]["pointer"] == f"/find/failures/{field}", r.text[:300]


@pytest.mark.parametrize("pattern", ["[" * glob.MAX_PATTERN, "*[" * (glob.MAX_PATTERN // 2), "[!]" * 85])
def test_the_longest_allowed_patterns_answer(client: TestClient, pattern: str) -> None:
    r = client.get(f"/memories/{PR2}/events", params={"task": pattern})
    assert r.status_code == 200 and r.json()["total"] == 0
