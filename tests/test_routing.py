"""The app's route table (`service.routing`): every router's routes declared on the app's own
router, first, served and documented exactly as FastAPI's inclusion of the same routers would."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.routing import APIRouter
from starlette.routing import Match

import service.app as service_app
from memories.store.sqlite import SQLiteStore
from service.auth import api_routes, role_of
from service.config import Settings

FASTAPIS_OWN = ("/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc")


def included(app: FastAPI, router: APIRouter) -> list:
    """How FastAPI itself puts a router into an app."""
    app.include_router(router)
    return []


@pytest.fixture()
def apps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[FastAPI, FastAPI]:
    store = SQLiteStore(tmp_path / "store")
    flat = service_app.create_app(Settings(), store)
    monkeypatch.setattr(service_app, "add_routes", included)
    return flat, service_app.create_app(Settings(), store)


def test_the_spec_and_the_guards_are_fastapis(apps: tuple[FastAPI, FastAPI]) -> None:
    flat, by_inclusion = apps
    assert flat.openapi() == by_inclusion.openapi()

    def table(app: FastAPI) -> list:
        return sorted((r.path_format, sorted(r.methods or ()), role_of(r), r.name) for r in api_routes(app))

    assert table(flat) == table(by_inclusion)


def test_ours_come_first_and_none_takes_fastapis_paths(apps: tuple[FastAPI, FastAPI]) -> None:
    flat, _ = apps
    paths = [getattr(r, "path", None) for r in flat.router.routes]
    first_own = min(paths.index(p) for p in FASTAPIS_OWN)
    ours = flat.router.routes[:first_own]
    declared = [r for name in service_app.ROUTERS for r in importlib.import_module(name).router.routes]
    assert [(r.path, r.methods) for r in ours] == [(r.path, r.methods) for r in declared]
    for path in FASTAPIS_OWN:
        scope = {"type": "http", "path": path, "root_path": "", "method": "GET"}
        assert all(r.matches(scope)[0] is Match.NONE for r in ours), path
