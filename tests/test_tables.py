"""Tables out: /query, the listings and /analytics as typed CSV and Parquet (pandas reads them)."""

from __future__ import annotations

import io
from types import SimpleNamespace

import pandas as pd
import pytest
from fastapi.testclient import TestClient

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.config import Settings
from tests.factories import memory_doc


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path_factory.mktemp("tables")))) as c:
        assert c.post("/memories", json=memory_doc("tab-1")).status_code == 201
        yield c


def frame(r, fmt: str) -> pd.DataFrame:
    assert r.status_code == 200, r.text
    if fmt == "csv":
        assert r.headers["content-type"].startswith("text/csv")
        return pd.read_csv(io.StringIO(r.text))
    assert r.headers["content-type"] == "application/vnd.apache.parquet"
    return pd.read_parquet(io.BytesIO(r.content))


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_listing_as_table_matches_json(client, fmt):
    js = client.get("/memories/tab-1/actions?limit=1000").json()["items"]
    df = frame(client.get(f"/memories/tab-1/actions?limit=1000&format={fmt}"), fmt)
    assert list(df["id"]) == [a["id"] for a in js]
    assert df["start"].dtype == "float64" and df["start"].tolist() == [a["start"] for a in js]


def test_query_and_analytics_by_accept_header(client):
    q = {"memory": "tab-1", "find": {"actions": {}}, "at": "end"}
    js = client.post("/query", json=q).json()
    df = frame(client.post("/query", json=q, headers={"Accept": "application/vnd.apache.parquet"}), "parquet")
    assert len(df) == js["total"] and set(df["entity"]) == {r["entity"] for r in js["rows"]}
    m = client.get("/analytics/errors").json()
    long = frame(client.get("/analytics/errors?format=csv"), "csv")
    assert list(long.columns) == ["row", "column", "count"] and long["count"].dtype == "int64"
    assert long["count"].sum() == m["total"]
    listing = frame(client.get("/memories?format=parquet"), "parquet")
    assert listing["id"].tolist() == ["tab-1"] and listing["counts.actions"].dtype == "int64"


def test_errors_stay_problem_json(client):
    r = client.get("/memories/nope/actions?format=csv")
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")
    assert client.get("/memories/tab-1/export?format=json").headers["content-type"].startswith("application/json")


def test_format_is_read_however_the_query_spells_it(client):
    """`format` percent-encoded, or after other parameters, asks for a table all the same; a query
    naming no format answers JSON."""
    assert frame(client.get("/memories/tab-1/actions?%66ormat=csv&limit=2"), "csv")["id"].size == 2
    assert frame(client.get("/memories/tab-1/actions?limit=2&format=csv"), "csv")["id"].size == 2
    plain = client.get("/memories/tab-1/actions?limit=2")
    assert plain.headers["content-type"].startswith("application/json") and len(plain.json()["items"]) == 2


# ------------------------------------------------------------------ negotiated by declaration
ODD_IDS = ["poseidon", "derived-run-3", "export-7", "csv", "pose", "mem-derive-export-csv"]


@pytest.fixture(scope="module")
def odd(tmp_path_factory):
    """Memories whose ids hold fragments of other routes' paths (`pose`, `derived`, `export`, `csv`)."""
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path_factory.mktemp("odd")))) as c:
        for memory_id in ODD_IDS:
            assert c.post("/memories", json=memory_doc(memory_id)).status_code == 201
        yield c


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
@pytest.mark.parametrize("memory_id", ODD_IDS)
def test_any_memory_id_answers_tables(odd, memory_id, fmt):
    js = odd.get(f"/memories/{memory_id}/actions?limit=1000").json()["items"]
    assert js, "the memory has actions"
    by_query = frame(odd.get(f"/memories/{memory_id}/actions?limit=1000&format={fmt}"), fmt)
    accept = {"Accept": "text/csv" if fmt == "csv" else "application/vnd.apache.parquet"}
    by_accept = frame(odd.get(f"/memories/{memory_id}/actions?limit=1000", headers=accept), fmt)
    for df in (by_query, by_accept):
        assert list(df["id"]) == [a["id"] for a in js]
    q = {"memory": memory_id, "find": {"actions": {}}, "at": "end"}
    rows = odd.post("/query", json=q).json()["rows"]
    df = frame(odd.post(f"/query?format={fmt}", json=q), fmt)
    assert len(df) == len(rows) and set(df["entity"]) == {r["entity"] for r in rows}


def test_a_route_declaring_no_table_keeps_its_own_format(odd):
    """The export's `format` is its own (JSON, Turtle, ...), whatever the memory is called."""
    for memory_id in ODD_IDS:
        r = odd.get(f"/memories/{memory_id}/export?format=json")
        assert r.status_code == 200 and r.json()["memory"]["id"] == memory_id
        # asking a non-table route for a table by `Accept` changes nothing either
        pose = odd.get(f"/memories/{memory_id}/export", headers={"Accept": "text/csv"})
        assert pose.status_code == 200 and pose.headers["content-type"].startswith("application/json")


def test_a_format_the_route_does_not_declare_points_at_format(odd):
    r = odd.get("/memories/poseidon/actions?format=xlsx")
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert [e["pointer"] for e in r.json()["errors"]] == ["/query/format"]
    assert "csv, parquet" in r.json()["detail"]


def test_table_routes_declare_their_formats_in_the_openapi_document(odd):
    from service.tables import DECLARED, declared

    paths = odd.get("/openapi.json").json()["paths"]
    content = paths["/memories/{memory_id}/actions"]["get"]["responses"]["200"]["content"]
    assert set(DECLARED.values()) <= set(content) and "application/json" in content
    assert not set(DECLARED.values()) & set(paths["/memories/{memory_id}/export"]["get"]["responses"]["200"]["content"])
    served = {r.path: declared(r) for r in odd.app.router.routes if hasattr(r, "responses")}
    assert served["/query"] == ("csv", "parquet") and served["/memories/{memory_id}/export"] == ()


def test_a_plain_answer_becomes_a_table_without_parsing_its_json(odd, monkeypatch):
    """`/query` answers `encodings.Json` of plain data: the table is built from that data; a
    listing page (JSON encoded once and kept) is parsed, as it must be."""
    import orjson

    from service import tables

    parsed = []
    loads = orjson.loads
    monkeypatch.setattr(tables, "orjson", SimpleNamespace(loads=lambda b: parsed.append(len(b)) or loads(b)))
    q = {"memory": "csv", "find": {"actions": {}}, "at": "end"}
    total = odd.post("/query", json=q).json()["total"]
    assert len(frame(odd.post("/query?format=parquet", json=q), "parquet")) == total
    assert parsed == []
    frame(odd.get("/memories/csv/actions?format=csv"), "csv")
    assert len(parsed) == 1
