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
from tests.conftest import store_url
from tests.factories import memory_doc


@pytest.fixture(params=["sqlite", pytest.param("mongodb", marks=pytest.mark.mongo)])
def url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    return store_url(request, request.param, tmp_path)


@pytest.fixture()
def store(url: str) -> Iterator[Store]:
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


def test_an_import_of_no_group_cannot_be_taken_private_by_a_group(store: Store, tmp_path: Path) -> None:
    """The import route keeps the same rule as PATCH and `POST /memories?replace=true`."""
    from tests.bags import Tf, tf_bag

    moves = [(round(0.5 * k * 1e9), [Tf(0.5 * k, "map", "base_link", (0.1 * k, 0, 0), (0, 0, 0, 1))]) for k in range(8)]
    bag = tf_bag(tmp_path / "open_tf", "ros1", moves)
    raw = {"Content-Type": "application/octet-stream"}
    url = f"/memories/import?format=rosbag&filename={bag.name}"
    with client(store) as c:
        r = c.post(url, headers=raw, content=bag.read_bytes())
        assert r.status_code == 201, r.text
    memory_id = r.json()["id"]
    assert Access.of(store.header(memory_id)) == Access(None, public=True)
    people = People(store, limited_to=(memory_id,))
    with client(store) as c:
        for who in (people.b_writer, people.a_writer):
            r = c.post(f"{url}&replace=true&visibility=private", headers={**raw, **who}, content=bag.read_bytes())
            assert r.status_code == 403 and "only admins" in r.json()["detail"], r.text
            assert Access.of(store.header(memory_id)) == Access(None, public=True)
        for who in (people.a_reader, people.b_reader, people.limited):
            assert visibility(c, memory_id, who) == "public"
        # re-imported as it is, by any writer: still of no group and public
        r = c.post(f"{url}&replace=true", headers={**raw, **people.b_writer}, content=bag.read_bytes())
        assert r.status_code == 201, r.text
        assert Access.of(store.header(memory_id)) == Access(None, public=True)
        # an admin may make it private, and it stays in no group
        r = c.post(f"{url}&replace=true&visibility=private", headers={**raw, **people.admin}, content=bag.read_bytes())
        assert r.status_code == 201, r.text
        assert Access.of(store.header(memory_id)) == Access(None, public=False)
        assert visibility(c, memory_id, people.a_reader) == 403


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


# ------------------------------------------------------------------ trained models
def upload_as(c: TestClient, doc: dict[str, Any], who: dict[str, str], query: str = "") -> str:
    r = c.post(f"/memories{query}", json=doc, headers=who)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def esec_body(name: str, *memories: str) -> dict[str, Any]:
    return {"name": name, "examples": [{"memory": m, "label": m.split("-")[0]} for m in memories], "epsilon": 42}


def test_esec_models_are_owned_like_memories(store: Store) -> None:
    from parsers.spatial.scenes import generate
    from tests.test_api_esec import demo_doc

    people = People(store, limited_to=("push-10", "put-10"))
    with client(store) as c:
        for label, seed in (("push", 10), ("put", 10), ("push", 11)):
            upload_as(c, demo_doc(generate(label, seed)), people.b_writer)  # private to group b
        upload_as(c, demo_doc(generate("put", 11)), people.a_writer, "?visibility=public")
        r = c.post("/esec/models", json=esec_body("bm", "push-10", "put-10"), headers=people.b_writer)
        assert r.status_code == 201 and r.json()["visibility"] == "private", r.text
        r = c.post("/esec/models", json=esec_body("bm3", "push-10", "put-10", "push-11"), headers=people.b_writer)
        assert r.status_code == 201
        # another group neither reads, lists, uses nor overwrites them
        r = c.get("/esec/models/bm", headers=people.a_reader)
        assert r.status_code == 403 and "another group" in r.json()["detail"]
        assert c.get("/esec/models", headers=people.a_reader).json()["items"] == []
        r = c.post("/esec/classify", json={"model": "bm", "memories": ["put-11"]}, headers=people.a_reader)
        assert r.status_code == 403 and r.json()["errors"][0]["pointer"] == "/model"
        r = c.post("/esec/models?replace=true", json=esec_body("bm", "put-11", "put-11"), headers=people.a_writer)
        assert r.status_code == 403
        assert [e["memory"] for e in c.get("/esec/models/bm", headers=people.b_reader).json()["examples"]] == [
            "push-10",
            "put-10",
        ]
        # the group reads and uses them; a limited token only those built from its memories
        assert [m["name"] for m in c.get("/esec/models", headers=people.b_reader).json()["items"]] == ["bm", "bm3"]
        assert [m["name"] for m in c.get("/esec/models", headers=people.limited).json()["items"]] == ["bm"]
        assert c.get("/esec/models/bm", headers=people.limited).status_code == 200
        r = c.get("/esec/models/bm3", headers=people.limited)
        assert r.status_code == 403 and "outside" in r.json()["detail"]
        # the owner group makes one public; a replace by the owner keeps that visibility
        again = esec_body("bm", "push-10", "put-10")
        r = c.post("/esec/models?replace=true&visibility=public", json=again, headers=people.b_writer)
        assert r.status_code == 201 and r.json()["visibility"] == "public"
        assert c.get("/esec/models/bm", headers=people.a_reader).status_code == 200
        r = c.post("/esec/models?replace=true", json=esec_body("bm", "push-10", "put-10"), headers=people.a_writer)
        assert r.status_code == 403  # public to read, still b's to change
        r = c.post("/esec/models?replace=true", json=esec_body("bm", "push-10", "put-10"), headers=people.b_writer)
        assert r.status_code == 201 and r.json()["visibility"] == "public"


def test_affordance_models_are_owned_like_memories(store: Store) -> None:
    from parsers.spatial.affordance import kitchen

    people = People(store, limited_to=("kitchen-200", "kitchen-201"))
    with client(store) as c:
        ids = [upload_as(c, kitchen.generate(200 + k), people.b_writer) for k in range(3)]
        public = upload_as(c, kitchen.generate(9000), people.a_writer, "?visibility=public")
        body = {"name": "ka", "memories": ids[:2], "kernel": "linear"}
        r = c.post("/affordances/models", json=body, headers=people.b_writer)
        assert r.status_code == 201 and r.json()["visibility"] == "private", r.text
        r = c.post("/affordances/models", json={**body, "name": "ka3", "memories": ids}, headers=people.b_writer)
        assert r.status_code == 201
        assert c.get("/affordances/models/ka", headers=people.a_reader).status_code == 403
        assert c.get("/affordances/models", headers=people.a_reader).json()["items"] == []
        r = c.get(f"/memories/{public}/affordances", params={"model": "ka"}, headers=people.a_reader)
        assert r.status_code == 403 and r.json()["errors"][0]["pointer"] == "/query/model"
        r = c.post("/affordances/models?replace=true", json={**body, "memories": [public]}, headers=people.a_writer)
        assert r.status_code == 403
        assert c.get("/affordances/models/ka", headers=people.b_reader).json()["memories"] == ids[:2]
        assert [m["name"] for m in c.get("/affordances/models", headers=people.limited).json()["items"]] == ["ka"]
        assert c.get("/affordances/models/ka3", headers=people.limited).status_code == 403
        r = c.get(f"/memories/{ids[0]}/affordances", params={"model": "ka"}, headers=people.limited)
        assert r.status_code == 200 and r.json()["model"] == "ka"
        # the shipped default model is everyone's
        assert c.get(f"/memories/{public}/affordances", headers=people.a_reader).json()["model"] == "maniac"


def test_models_stored_before_owners_get_the_owner_of_their_memories(url: str, store: Store) -> None:
    from typer.testing import CliRunner

    from service import esec
    from service.cli import app

    people = People(store)
    with client(store) as c:
        upload_as(c, memory_doc("b1"), people.b_writer)
        upload_as(c, memory_doc("b2"), people.b_writer)
        upload_as(c, memory_doc("p1"), people.a_writer, "?visibility=public")
        upload_as(c, memory_doc("a1"), people.a_writer)

    def legacy(*memories: str) -> dict[str, Any]:  # what an older version stored: no owner
        return {"name": "old", "examples": [{"memory": m, "label": "x"} for m in memories], "skipped": []}

    for name, memories in (("of-b", ("b1", "b2")), ("public", ("p1",)), ("mixed", ("b1", "a1")), ("gone", ("zz",))):
        store.put_doc(esec.MODELS, name, {**legacy(*memories), "name": name})

    def seen() -> dict[str, list[str]]:
        with client(store) as c:
            return {
                who: [m["name"] for m in c.get("/esec/models", headers=getattr(people, who)).json()["items"]]
                for who in ("a_reader", "b_reader", "admin")
            }

    want = {"a_reader": ["public"], "b_reader": ["of-b", "public"], "admin": ["gone", "mixed", "of-b", "public"]}
    assert seen() == want  # read as their memories are, before any migration
    result = CliRunner().invoke(app, ["migrate", "--store", url])
    assert result.exit_code == 0 and "owners written into 4 esec models" in result.output, result.output
    assert store.get_doc(esec.MODELS, "of-b")["owner"] == {"group": "b", "public": False, "memories": ["b1", "b2"]}
    assert store.get_doc(esec.MODELS, "mixed")["owner"]["group"] is None
    assert seen() == want  # the same after it, now written down
    result = CliRunner().invoke(app, ["migrate", "--store", url])
    assert "owners written" not in result.output


# ------------------------------------------------------------------ a visibility change racing a write
def test_a_replace_racing_a_patch_to_private_never_leaves_the_memory_public(
    store: Store, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The PATCH lands while the replace is writing (after it read the header): the PATCH is
    answered 200 and the memory stays private, whichever store (on MongoDB the replace loses its
    commit and is retried on the new access; SQLite holds its write lock, the PATCH waits)."""
    from tests.store_suite import MidWrite

    people = People(store)
    with client(store) as c:
        upload_as(c, memory_doc("raced"), people.a_writer, "?visibility=public")
        patched: list[int] = []

        def patch() -> None:
            r = c.patch("/memories/raced", json={"visibility": "private"}, headers=people.a_writer)
            patched.append(r.status_code)

        racer = MidWrite(monkeypatch, patch, 0.5 if store.name == "sqlite" else 60.0)
        replaced = memory_doc("raced")
        replaced["memory"]["name"] = "replaced"
        r = c.post("/memories?replace=true", json=replaced, headers=people.a_writer)
        racer.join()
        monkeypatch.undo()
        assert r.status_code == 201 and patched == [200]
        assert racer.landed == (store.name != "sqlite")
        assert c.get("/memories/raced", headers=people.a_reader).json()["name"] == "replaced"
        assert visibility(c, "raced", people.a_reader) == "private"
        assert visibility(c, "raced", people.b_reader) == 403
        assert Access.of(store.header("raced")) == Access("a", public=False)
