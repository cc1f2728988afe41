"""One way in: REST imports, `robomemory load` and `robomemory validate` give the same ids,
the same conflicts and the same messages; importers are found through the registry."""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path

import bson
import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from memories import importers
from memories.store.sqlite import SQLiteStore
from service import pipeline
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from tests.knowrob import LOGS, need

CRAM = LOGS / "robots" / "cram" / "pick-and-place" / "cram_log.owl"
START = datetime(2024, 1, 24, 10, 0, 0)
runner = CliRunner()


def tf_dump(n: int = 20) -> bytes:
    docs = [
        {
            "header": {"seq": i, "stamp": START + timedelta(seconds=i / 10), "frame_id": "map"},
            "child_frame_id": "base",
            "transform": {
                "translation": {"x": i / 100, "y": 0.0, "z": 0.0},
                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }
        for i in range(n)
    ]
    return b"".join(bson.encode(d) for d in docs)


@pytest.fixture()
def dump_dir(tmp_path: Path) -> Path:
    root = tmp_path / "neem_7"
    (root / "roslog").mkdir(parents=True)
    (root / "roslog" / "tf.bson").write_bytes(tf_dump())
    (root / "README.txt").write_text("not a dump file: no importer reads it")
    return root


def test_every_importer_declares_name_accepts_and_read():
    for name in importers.IMPORTERS:
        imp = importers.get_importer(name)
        assert imp.name == name and callable(imp.accepts) and callable(imp.read)
    assert importers.detect("logs/cram_log.owl", b"").name == "knowrob-owl"
    rdf_xml = b'<?xml version="1.0"?>\n<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">'
    assert importers.detect("export", rdf_xml).name == "knowrob-owl"
    assert importers.detect("roslog/tf.bson", b"\x10\x00").name == "knowrob-mongodump"
    assert importers.detect("memory.json", b'{"format": "robomemory/1"}') is None


def test_a_directory_contributes_the_files_its_importer_reads(dump_dir: Path):
    src = importers.source(dump_dir)
    assert src.importer is not None and src.importer.name == "knowrob-mongodump"
    assert list(src.files) == ["roslog/tf.bson"] and src.name == "neem_7"


def test_load_dir_twice_conflicts_like_rest(tmp_path: Path, dump_dir: Path):
    store = str(tmp_path / "store")
    first = runner.invoke(cli, ["load", str(dump_dir), "--store", store])
    assert first.exit_code == 0, first.output
    again = runner.invoke(cli, ["load", str(dump_dir), "--store", store])
    ids = SQLiteStore(tmp_path / "store").memory_ids()
    assert len(ids) == 1
    assert again.exit_code == 1 and f"already stored as {ids[0]}; use --replace" in again.output
    # the same bytes over REST are the same memory: a 409, not a copy
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as client:
        files = {"tf.bson": ("tf.bson", (dump_dir / "roslog" / "tf.bson").read_bytes())}
        r = client.post("/memories/import?format=knowrob-mongodump", files=files)
        assert r.status_code == 409, r.text
        assert r.json()["detail"] == f"memory {ids[0]!r} is stored already; use ?replace=true"
    assert runner.invoke(cli, ["load", str(dump_dir), "--store", store, "--replace"]).exit_code == 0
    assert SQLiteStore(tmp_path / "store").memory_ids() == ids


def test_validate_store_knows_an_imported_log(tmp_path: Path, dump_dir: Path):
    store = str(tmp_path / "store")
    before = runner.invoke(cli, ["validate", str(dump_dir), "--store", store])
    assert before.exit_code == 0 and "is new" in before.output
    assert runner.invoke(cli, ["load", str(dump_dir), "--store", store]).exit_code == 0
    after = runner.invoke(cli, ["validate", str(dump_dir), "--store", store])
    assert after.exit_code == 0 and "is stored already" in after.output


def test_owl_log_has_one_id_whichever_way_in(tmp_path: Path):
    data = need(CRAM).read_bytes()
    store = str(tmp_path / "store")
    assert runner.invoke(cli, ["load", str(CRAM), "--store", store]).exit_code == 0
    (stored,) = SQLiteStore(tmp_path / "store").memory_ids()
    assert pipeline.check_path(CRAM).id == stored
    assert "is stored already" in runner.invoke(cli, ["validate", str(CRAM), "--store", store]).output
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as client:
        assert (
            client.post(
                "/memories/import?format=knowrob-owl",
                headers={"Content-Type": "application/octet-stream"},
                content=data,
            ).status_code
            == 409
        )
        multipart = client.post("/memories/import?format=knowrob-owl", files={"log": ("cram_log.owl", data)})
        assert multipart.status_code == 409


def test_a_directory_nothing_reads_is_rejected_with_a_message(tmp_path: Path):
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    (tmp_path / "empty" / "sub" / "notes.txt").write_text("x")
    result = runner.invoke(cli, ["validate", str(tmp_path / "empty")])
    assert result.exit_code == 1 and "no file any importer reads" in result.output


def test_an_importer_crash_is_a_422_with_its_traceback_in_the_log(tmp_path: Path, monkeypatch, caplog):
    def broken(files, name=None):
        raise ZeroDivisionError("boom")

    accepts = importers.get_importer("knowrob-owl").accepts
    monkeypatch.setattr(pipeline, "get_importer", lambda fmt: importers.Importer(fmt, accepts, broken))
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as client:
        r = client.post(
            "/memories/import?format=knowrob-owl",
            headers={"Content-Type": "application/octet-stream"},
            content=b"<rdf:RDF/>",
        )
    assert r.status_code == 422 and r.json()["title"] == "Import failed"
    assert "Traceback" not in r.text and "ZeroDivisionError: boom" in r.json()["detail"]
    crash = [rec for rec in caplog.records if rec.exc_info and rec.name == "service.pipeline"]
    assert crash and crash[0].exc_info[0] is ZeroDivisionError
    assert crash[0].request_id == r.headers["x-request-id"] == r.json()["request_id"]
