"""Who owns what, on both stores, over the REST API with tokens of several roles and groups:
memories stored while authentication was off belong to no group (only admins change their
visibility), a visibility change never moves a memory to another group, and trained models
(ESEC, affordances) are owned and shown like memories."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from memories import tokens
from memories.store import open_store
from memories.store.base import Access, Store
from service.app import create_app
from service.config import Settings
from tests.conftest import MongoServer, fresh_database_name
from tests.factories import memory_doc


@pytest.fixture(params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    if request.param == "sqlite":
        url = str(tmp_path / "store")
    else:
        server: MongoServer = request.getfixturevalue("secantus_server")
        url = server.url(fresh_database_name())
    s = open_store(url)
    try:
        yield s
    finally:
        s.close()


def bearer(secret: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {secret}"}


def client(store: Store) -> TestClient:
    return TestClient(create_app(Settings(), store))


class People:
    """Tokens of two groups (`a`, `b`), an admin of a third, and a reader limited to memories."""

    def __init__(self, store: Store, limited_to: tuple[str, ...] = ("open",)) -> None:
        self.a_writer = bearer(tokens.create(store, "writer", group="a")[1])
        self.a_reader = bearer(tokens.create(store, "reader", group="a")[1])
        self.b_writer = bearer(tokens.create(store, "writer", group="b")[1])
        self.b_reader = bearer(tokens.create(store, "reader", group="b")[1])
        self.admin = bearer(tokens.create(store, "admin", group="ops")[1])
        self.limited = bearer(tokens.create(store, "reader", group="b", memories=list(limited_to))[1])


def listed(c: TestClient, who: dict[str, str]) -> list[str]:
    return [m["id"] for m in c.get("/memories", headers=who).json()["items"]]


def visibility(c: TestClient, memory_id: str, who: dict[str, str]) -> Any:
    r = c.get(f"/memories/{memory_id}", headers=who)
    return r.json()["visibility"] if r.status_code == 200 else r.status_code


# ------------------------------------------------------------------ memories of no group
def test_a_memory_stored_with_auth_off_cannot_be_taken_by_a_group(store: Store) -> None:
    with client(store) as c:
        assert c.post("/memories", json=memory_doc("open")).status_code == 201
    people = People(store)
    with client(store) as c:
        r = c.patch("/memories/open", json={"visibility": "private"}, headers=people.b_writer)
        assert r.status_code == 403 and "only admins" in r.json()["detail"]
        r = c.post("/memories?replace=true&visibility=private", json=memory_doc("open"), headers=people.b_writer)
        assert r.status_code == 403
        assert Access.of(store.header("open")) == Access(None, public=True)
        assert visibility(c, "open", people.a_reader) == "public" and "open" in listed(c, people.a_reader)
        # what any writer may still do: keep it public, add to it, re-upload it as it is
        assert c.patch("/memories/open", json={"visibility": "public"}, headers=people.b_writer).status_code == 200
        assert c.post("/memories?replace=true", json=memory_doc("open"), headers=people.b_writer).status_code == 201
        assert Access.of(store.header("open")) == Access(None, public=True)
        # an admin may make it private: then it is for admins only, and stays in no group
        r = c.patch("/memories/open", json={"visibility": "private"}, headers=people.admin)
        assert r.status_code == 200 and r.json()["visibility"] == "private"
        assert Access.of(store.header("open")) == Access(None, public=False)
        for who in (people.a_reader, people.b_reader, people.b_writer, people.limited):
            assert visibility(c, "open", who) == 403
            assert "open" not in listed(c, who)
        assert c.patch("/memories/open", json={"visibility": "public"}, headers=people.b_writer).status_code == 403
        assert "open" in listed(c, people.admin)
        assert c.patch("/memories/open", json={"visibility": "public"}, headers=people.admin).status_code == 200
        assert visibility(c, "open", people.b_reader) == "public"


def test_a_visibility_change_keeps_the_memory_in_its_group(store: Store) -> None:
    people = People(store)
    with client(store) as c:
        r = c.post("/memories?visibility=public", json=memory_doc("mine"), headers=people.a_writer)
        assert r.status_code == 201
        assert c.patch("/memories/mine", json={"visibility": "private"}, headers=people.b_writer).status_code == 403
        assert c.patch("/memories/mine", json={"visibility": "private"}, headers=people.admin).status_code == 200
        assert Access.of(store.header("mine")) == Access("a", public=False)  # not the admin's group
        assert visibility(c, "mine", people.a_reader) == "private"
        assert visibility(c, "mine", people.b_reader) == 403
        r = c.post("/memories?replace=true&visibility=public", json=memory_doc("mine"), headers=people.admin)
        assert r.status_code == 201 and Access.of(store.header("mine")) == Access("a", public=True)
        assert c.patch("/memories/mine", json={"visibility": "private"}, headers=people.a_writer).status_code == 200
        assert Access.of(store.header("mine")) == Access("a", public=False)
