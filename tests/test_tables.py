"""Tables out: /query, the listings and /analytics as typed CSV and Parquet (pandas reads them)."""

from __future__ import annotations

import io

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
