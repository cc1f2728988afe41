"""Every size, rate and time is bounded (`service/config.py`), and each bound answers a 4xx
problem that names the setting, leaving the store as it was."""

from __future__ import annotations

import io
import time
import zipfile
from functools import partial

import numpy as np
import pytest

from memories.npz import read_npz
from memories.store.sqlite import SQLiteStore
from memories.validation import InvalidMemory, TooLarge
from service.interrupt import Interrupted, run_with_timeout
from service.limits import bodyless
from tests.factories import client, memory_doc, sqlite_store, upload_of, zeros_npz  # noqa: F401 - the `store` fixture
from tests.factories import problem as any_problem

OWL_HEAD = b'<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n'
OWL_BODY = (
    b'<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" '
    b'xmlns:owl="http://www.w3.org/2002/07/owl#"><owl:Ontology rdf:about="x&e;"/></rdf:RDF>'
)

#: every bound's refusal names the field it refused
problem = partial(any_problem, errors=True)


def npz_bytes(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def lying_npy_npz(claimed: int) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (claimed,)})
        z.writestr("p/t.npy", header.getvalue() + bytes(64))
    return buf.getvalue()


# ------------------------------------------------------------------ bodies and uploads
def test_json_body_bound(store: SQLiteStore) -> None:
    with client(store, max_json=2000) as c:
        body = problem(c.post("/memories", json=memory_doc("big")), 413)
        assert "ROBOMEMORY_MAX_JSON" in body["detail"]
        assert c.get("/memories").json()["total"] == 0


def test_samples_per_upload_bound(store: SQLiteStore) -> None:
    with client(store, max_samples=50) as c:
        body = problem(c.post("/memories", json=memory_doc("many")), 413)
        assert body["title"] == "Too many samples" and body["errors"][0]["pointer"].startswith("/poses/")
        assert "ROBOMEMORY_MAX_SAMPLES" in body["errors"][0]["detail"]
        assert c.get("/memories").json()["total"] == 0


def test_deflated_bomb_is_refused_before_decompressing(store: SQLiteStore) -> None:
    bomb = zeros_npz(2**27)  # 1 GiB of zeros in about 1 MB
    assert len(bomb) < 2 * 1024 * 1024
    with client(store, max_npz_bytes=64 * 1024 * 1024) as c:
        body = problem(c.post("/memories", files=upload_of(bomb)), 413)
        assert "ROBOMEMORY_MAX_NPZ_BYTES" in body["detail"]
    with pytest.raises(TooLarge):
        read_npz(bomb, "bomb", 2**20)


def test_npy_header_claiming_more_than_it_holds(store: SQLiteStore) -> None:
    with client(store) as c:
        body = problem(c.post("/memories", files=upload_of(lying_npy_npz(2**40))), 422)
        assert "claims 8796093022208 bytes" in body["detail"]
    with pytest.raises(InvalidMemory, match="claims"):
        read_npz(lying_npy_npz(2**40), "liar", 2**62)


def test_npz_that_is_not_an_archive_or_holds_objects() -> None:
    with pytest.raises(InvalidMemory, match="not a readable"):
        read_npz(b"PK\x03\x04 not really", "x", 2**20)
    buf = io.BytesIO()
    np.savez(buf, a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(InvalidMemory, match="dtype object"):
        read_npz(buf.getvalue(), "o", 2**20)
    t = np.arange(5.0)
    assert np.array_equal(read_npz(npz_bytes(**{"p/t": t}), "ok", 2**20)["p/t"], t)


def test_npz_member_without_a_name_is_refused() -> None:
    """Found by bench/fuzz.py: `ZipInfo.is_dir` raised IndexError on an empty name (a 500)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr(zipfile.ZipInfo(""), b"\x93NUMPY")
    with pytest.raises(InvalidMemory, match="without a name"):
        read_npz(buf.getvalue(), "nameless", 2**20)


# ------------------------------------------------------------------ XML entities
def owl_with(entities: bytes, body: bytes = OWL_BODY) -> bytes:
    return OWL_HEAD + entities + b"]>\n" + body


def test_nested_entities_are_refused_before_parsing(store: SQLiteStore) -> None:
    levels = (
        b'<!ENTITY e0 "lol">\n'
        + b"".join(f'<!ENTITY e{i} "{f"&e{i - 1};" * 10}">\n'.encode() for i in range(1, 10))
        + b'<!ENTITY e "&e9;">\n'
    )
    with client(store) as c:
        started = time.monotonic()
        r = c.post(
            "/memories/import?format=knowrob-owl",
            content=owl_with(levels),
            headers={"Content-Type": "application/rdf+xml"},
        )
        elapsed = time.monotonic() - started
        body = problem(r, 422)
        assert body["title"] == "Unsafe XML" and "nested" in body["detail"]
        assert elapsed < 60  # it answered at all: nine levels used to never answer
        assert c.get("/memories").json()["total"] == 0


def test_external_and_parameter_entities_are_refused(store: SQLiteStore) -> None:
    with client(store) as c:
        for entity in (b'<!ENTITY e SYSTEM "file:///etc/passwd">\n', b'<!ENTITY % p SYSTEM "http://127.0.0.1:1/x">\n'):
            r = c.post(
                "/memories/import?format=knowrob-owl",
                headers={"Content-Type": "application/octet-stream"},
                content=owl_with(entity),
            )
            assert problem(r, 422)["title"] == "Unsafe XML"


def test_flat_entities_of_real_logs_are_accepted_within_the_budget(store: SQLiteStore) -> None:
    flat = b'<!ENTITY e "http://knowrob.org/kb/knowrob.owl#">\n'
    with client(store, max_xml_entity_bytes=10) as c:
        body = problem(
            c.post(
                "/memories/import?format=knowrob-owl",
                headers={"Content-Type": "application/octet-stream"},
                content=owl_with(flat),
            ),
            422,
        )
        assert "ROBOMEMORY_MAX_XML_ENTITY_BYTES" in body["detail"]
    with client(store) as c:
        r = c.post(
            "/memories/import?format=knowrob-owl",
            headers={"Content-Type": "application/octet-stream"},
            content=owl_with(flat),
        )
        assert r.status_code != 422 or "Unsafe XML" not in r.text  # screened through; the importer decides


# ------------------------------------------------------------------ answers
@pytest.fixture()
def loaded(store: SQLiteStore) -> SQLiteStore:
    with client(store) as c:
        assert c.post("/memories", json=memory_doc("m")).status_code == 201
    return store


def test_trajectory_rate_and_samples(loaded: SQLiteStore) -> None:
    with client(loaded, max_rate=100.0, max_trajectory_samples=500) as c:
        base = "/memories/m/trajectory?frame=base_link"
        for rate in ("1e5", "1e12", "inf", "nan"):
            body = problem(c.get(f"{base}&rate={rate}"), 422)
            assert body["errors"][0]["pointer"] == "/query/rate", (rate, body)
        body = problem(c.get(f"{base}&rate=50"), 422)  # 20 s at 50 Hz: 1001 > 500 samples
        assert body["title"] == "Too many samples" and body["limit"] == 500
        assert c.get(f"{base}&rate=20").status_code == 200
        assert 300 < len(c.get(f"{base}&rate=20").json()["t"]) <= 401


def test_query_ids_are_deduplicated_and_bounded(loaded: SQLiteStore) -> None:
    with client(loaded, max_query_ids=3) as c:
        once = c.post("/query", json={"memory": "m", "find": {"actions": {}}}).json()
        many = c.post("/query", json={"memory": ["m"] * 10_000, "find": {"actions": {}}}).json()
        assert many["total"] == once["total"] == 3
        body = problem(c.post("/query", json={"memory": ["a", "b", "c", "d"], "find": {"actions": {}}}), 422)
        assert body["errors"][0]["pointer"] == "/memory"
        ids = {"find": {"actions": {"id": ["x1", "x2", "x3", "x4"]}}}
        assert problem(c.post("/query", json=ids), 422)["errors"][0]["pointer"] == "/find/actions/id"


def test_result_rows_bound(loaded: SQLiteStore) -> None:
    with client(loaded, max_rows=2) as c:
        body = problem(c.post("/query", json={"find": {"actions": {}}, "limit": 3}), 422)
        assert body["errors"][0]["pointer"] == "/limit"
        assert len(c.post("/query", json={"find": {"actions": {}}, "limit": 2}).json()["rows"]) == 2
        r = c.post("/sparql", json={"memory": "m", "query": "SELECT ?s WHERE { ?s ?p ?o }"})
        assert problem(r, 422)["title"] == "Too many solutions"
        r = c.post("/sparql", json={"memory": "m", "query": "SELECT ?s WHERE { ?s ?p ?o } LIMIT 2"})
        assert len(r.json()["results"]["bindings"]) == 2


def test_esec_columns_bound(store: SQLiteStore) -> None:
    chain = {"rows": [["H", "M"]], "times": [float(i) for i in range(12_000)], "touching": [["T"] * 12_000]}
    with client(store, max_esec_columns=100) as c:
        body = problem(c.post("/esec/similarity", json={"a": chain, "b": chain}), 422)
        assert body["errors"][0]["pointer"] == "/a/times" and "ROBOMEMORY_MAX_ESEC_COLUMNS" in body["detail"]


def test_offsets_and_huge_numbers_are_4xx(loaded: SQLiteStore) -> None:
    with client(loaded) as c:
        assert c.get(f"/memories?offset={2**63}").status_code == 422
        assert c.get(f"/memories/m/events?offset={2**63}").status_code == 422
        assert c.get("/memories?offset=9007199254740992").status_code == 200


# ------------------------------------------------------------------ query time
def test_python_work_is_interrupted() -> None:
    def spin() -> None:
        while True:
            pass

    started = time.monotonic()
    with pytest.raises(Interrupted):
        run_with_timeout(spin, 0.2)
    assert time.monotonic() - started < 30
    assert run_with_timeout(lambda: 42, 5) == 42
    with pytest.raises(ZeroDivisionError):
        run_with_timeout(lambda: 1 / 0, 5)


def test_json_query_time_limit(loaded: SQLiteStore, monkeypatch: pytest.MonkeyPatch) -> None:
    from memories.query import language

    real = language.memory_rows

    def slow(*args, **kwargs):  # noqa: ANN002, ANN003
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            pass
        return real(*args, **kwargs)

    monkeypatch.setattr(language, "memory_rows", slow)
    with client(loaded, query_timeout=0.5) as c:
        body = problem(c.post("/query", json={"find": {"actions": {}}}), 422)
        assert body["title"] == "Query timed out" and body["timeout"] == 0.5
        monkeypatch.setattr(language, "memory_rows", real)
        assert c.post("/query", json={"find": {"actions": {}}}).status_code == 200  # and it goes on


@pytest.mark.parametrize(
    ("headers", "has_body"),
    [
        ([], False),
        ([(b"host", b"x"), (b"content-length", b"0")], False),
        ([(b"content-length", b"12")], True),
        ([(b"transfer-encoding", b"chunked")], True),
        ([(b"content-length", b"0"), (b"content-length", b"5")], True),  # conflicting: counted
    ],
)
def test_what_counts_as_a_body(headers: list[tuple[bytes, bytes]], has_body: bool) -> None:
    """The body guards step aside only for requests that cannot carry a body."""
    assert bodyless(headers) is not has_body
