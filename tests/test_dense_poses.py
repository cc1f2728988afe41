"""Dense pose recordings over HTTP on both stores: 270,000 samples within 10 s (a 17 MB upload,
more than one MongoDB document holds) are stored (201) and answer pose lookups exactly
as uploaded, on MongoDB as on SQLite (buckets are cut by bytes as well as by seconds)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from memories.store import open_store
from service.app import create_app
from service.config import Settings
from tests.conftest import store_url
from tests.factories import memory_doc, npz_upload

SAMPLES = 270_000


@pytest.fixture(params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def client(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[TestClient]:
    store = open_store(store_url(request, request.param, tmp_path))
    try:
        with TestClient(create_app(Settings(), store)) as c:
            yield c
    finally:
        store.close()


def dense_upload(memory_id: str) -> tuple[dict, dict[str, np.ndarray]]:
    """The factory memory with one more frame sampled 27 kHz for its first 10 s, as .npz parts."""
    rng = np.random.default_rng(7)
    t = np.arange(SAMPLES) * (10.0 / SAMPLES)
    position = np.cumsum(rng.normal(0, 1e-4, (SAMPLES, 3)), axis=0)
    q = rng.normal(size=(SAMPLES, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    doc = memory_doc(memory_id)
    doc["poses"].append({"frame": "wrist", "parent": "map", "npz": "wrist"})
    return doc, {"wrist/t": t, "wrist/position": position, "wrist/orientation": q}


def test_a_dense_recording_stores_and_reads_back_on_both_stores(client: TestClient) -> None:
    doc, arrays = dense_upload("dense")
    r = client.post("/memories", files=npz_upload(doc, arrays))
    assert r.status_code == 201, r.text
    head = client.get("/memories/dense").json()
    assert "wrist" in head["frames"]
    t, position, q = arrays["wrist/t"], arrays["wrist/position"], arrays["wrist/orientation"]
    for i in (0, 1, 65_535, 65_536, 131_072, SAMPLES // 2 + 3, SAMPLES - 1):
        params = {"frame": "wrist", "at": repr(float(t[i])), "relative_to": "map"}
        got = client.get("/memories/dense/pose", params=params)
        assert got.status_code == 200, got.text
        pose = got.json()
        assert pose["position"] == position[i].tolist()
        assert np.allclose(np.abs(np.dot(pose["orientation"], q[i])), 1.0, atol=1e-12)
    picked = np.linspace(0, SAMPLES - 1, 2_000).astype(int)  # across every bucket, one batch
    body = {"frame": "wrist", "relative_to": "map", "interpolation": "step", "times": t[picked].tolist()}
    batch = client.post("/memories/dense/poses", json=body)
    assert batch.status_code == 200, batch.text
    assert np.asarray(batch.json()["position"]).tobytes() == position[picked].tobytes()
