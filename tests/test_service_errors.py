"""One error and logging vocabulary: problems carry pointers and the request id, unexpected
errors are logged with their traceback and answered without it, settings come from one place."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from fastapi import APIRouter
from fastapi.testclient import TestClient
from pydantic import BaseModel, Field, ValidationError

from memories.store.sqlite import SQLiteStore
from service import logs
from service.app import create_app
from service.config import Settings
from service.problems import Problem


def test_problem_at_points_at_one_field():
    body = Problem.at(422, "Invalid interval", "/query/during", "end before start").body()
    assert body == {
        "type": "about:blank",
        "title": "Invalid interval",
        "status": 422,
        "detail": "/query/during: end before start",
        "errors": [{"pointer": "/query/during", "detail": "end before start"}],
    }
    assert (
        Problem.at(400, "Empty body", "", "empty body", summary="nothing to import").body()["detail"]
        == "nothing to import"
    )


def test_problem_from_pydantic_points_into_the_body():
    class Example(BaseModel):
        label: str = Field(min_length=1)

    class Body(BaseModel):
        examples: list[Example]

    with pytest.raises(ValidationError) as info:
        Body.model_validate({"examples": [{"label": "a"}, {"label": ""}]})
    direct = Problem.from_pydantic(info.value.errors()).body()
    via_fastapi = Problem.from_pydantic([{**e, "loc": ("body", *e["loc"])} for e in info.value.errors()]).body()
    assert direct == via_fastapi
    assert direct["errors"][0]["pointer"] == "/examples/1/label" and direct["title"] == "Invalid request"


@pytest.fixture()
def app(tmp_path: Path):
    app = create_app(Settings(), SQLiteStore(tmp_path / "store"))
    crash = APIRouter()

    @crash.get("/crash")
    def crashing() -> dict:
        raise RuntimeError("secret internals")

    app.include_router(crash)
    return app


def test_request_id_in_header_problem_and_log_lines(app, caplog):
    caplog.set_level(logging.INFO)
    with TestClient(app) as client:
        r = client.get("/memories/nope")
        mine = client.get("/memories/nope", headers={"X-Request-ID": "trace-42"})
        odd = client.get("/memories/nope", headers={"X-Request-ID": "has spaces and {json}"})
    rid = r.headers["x-request-id"]
    assert r.status_code == 404 and r.json()["request_id"] == rid
    assert mine.headers["x-request-id"] == "trace-42" and mine.json()["request_id"] == "trace-42"
    assert odd.headers["x-request-id"] != "has spaces and {json}"
    made = [r.headers["x-request-id"], odd.headers["x-request-id"]]
    assert made[0] != made[1] and all(len(m) == 32 and int(m, 16) >= 0 for m in made)  # 128 bits, hex
    access = [rec for rec in caplog.records if rec.name == "robomemory.access"]
    assert {rec.request_id for rec in access} >= {rid, "trace-42"}
    assert any("/memories/nope 404" in rec.getMessage() for rec in access)


def test_validation_errors_of_query_parameters_are_problems(app):
    with TestClient(app) as client:
        r = client.get("/memories?limit=0")
    body = r.json()
    assert r.status_code == 422 and body["title"] == "Invalid request"
    assert body["errors"][0]["pointer"] == "/query/limit" and body["detail"].startswith("/query/limit: ")
    assert body["request_id"] == r.headers["x-request-id"]


def test_unexpected_error_is_logged_not_sent(app, caplog):
    with TestClient(app) as client:
        r = client.get("/crash")
    assert r.status_code == 500 and r.headers["content-type"].startswith("application/problem+json")
    assert "secret internals" not in r.text and "Traceback" not in r.text
    rid = r.json()["request_id"]
    logged = [rec for rec in caplog.records if rec.exc_info and rec.request_id == rid]
    assert logged and "secret internals" in str(logged[0].exc_info[1])


def test_json_log_lines_carry_the_request_id(capsys):
    logs.configure("info", json_lines=True)
    try:
        token = logs.REQUEST_ID.set("abc123")
        try:
            logging.getLogger("robomemory.test").warning("hello %s", "world")
        finally:
            logs.REQUEST_ID.reset(token)
        line = capsys.readouterr().err.strip().splitlines()[-1]
        record = json.loads(line)
        assert record["request_id"] == "abc123" and record["message"] == "hello world"
        assert record["level"] == "WARNING" and record["logger"] == "robomemory.test"
    finally:
        logs.configure("warning")


def test_settings_are_read_from_the_environment(monkeypatch):
    monkeypatch.setenv("ROBOMEMORY_MAX_BODY", "1024")
    monkeypatch.setenv("ROBOMEMORY_SPARQL_WORKERS", "3")
    monkeypatch.setenv("LOG_LEVEL", "WARNING")
    s = Settings()
    assert (s.max_body, s.max_part, s.sparql_workers, s.log_level) == (1024, 1024, 3, "warning")
    monkeypatch.setenv("ROBOMEMORY_LOG_LEVEL", "debug")
    assert Settings().log_level == "debug"
