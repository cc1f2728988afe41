"""Tokens and roles: open while the store holds no token, 401 without a valid token, 403 for the
wrong role or memory, per-memory visibility by group, revocation at once, and the request guards
(content type, foreign origins, CORS, rate limit)."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi.testclient import TestClient

from memories import tokens
from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.auth import PUBLIC, api_routes, role_of
from service.config import Settings
from tests.factories import client as client_for
from tests.factories import memory_doc, sqlite_store  # noqa: F401 - the `store` fixture

SAMPLE = Path(__file__).resolve().parents[1] / "memories" / "samples" / "pouring.json"


def bearer(secret: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {secret}"}


def doc(memory_id: str) -> dict:
    d = memory_doc(memory_id)
    return d


# ------------------------------------------------------------------ open while no token
def test_open_without_tokens_and_auth_on_once_a_token_exists(store: SQLiteStore) -> None:
    with client_for(store) as c:
        assert c.get("/health").json()["auth"] == "off"
        assert c.post("/memories", json=doc("m1")).status_code == 201  # no token needed
        assert c.delete("/memories/m1").status_code == 204
        _, secret = tokens.create(store, "reader")  # made while the server runs
        assert c.get("/health").json()["auth"] == "on"
        r = c.get("/memories")
        assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer")
        assert r.headers["content-type"].startswith("application/problem+json") and r.json()["errors"]
        assert c.get("/memories", headers=bearer(secret)).status_code == 200


def test_open_mode_serves_local_clients_only(store: SQLiteStore) -> None:
    app = create_app(Settings(), store)
    with TestClient(app, client=("10.1.2.3", 5555)) as remote:
        r = remote.get("/memories")
        assert r.status_code == 403 and "only local clients" in r.json()["detail"]
    with TestClient(app, base_url="http://127.0.0.1:8000", client=("127.0.0.1", 5555)) as local:
        assert local.get("/memories").status_code == 200


# ------------------------------------------------------------------ 401 / 403 by role
def test_each_role_does_what_it_may(store: SQLiteStore) -> None:
    _, admin = tokens.create(store, "admin")
    _, writer = tokens.create(store, "writer", group="lab")
    _, reader = tokens.create(store, "reader", group="lab")
    with client_for(store) as c:
        assert c.post("/memories", json=doc("m1")).status_code == 401
        assert c.post("/memories", json=doc("m1"), headers=bearer("rm_0123456789ab_" + "x" * 43)).status_code == 401
        assert c.post("/memories", json=doc("m1"), headers={"Authorization": "Basic abc"}).status_code == 401
        r = c.post("/memories", json=doc("m1"), headers=bearer(reader))
        assert r.status_code == 403 and "writer" in r.json()["detail"]
        assert c.post("/memories", json=doc("m1"), headers=bearer(writer)).status_code == 201
        assert c.get("/memories/m1", headers=bearer(reader)).status_code == 200  # same group
        assert c.post("/query", json={"find": {"actions": {}}}, headers=bearer(reader)).status_code == 200
        assert c.post("/memories/m1/derive", headers=bearer(reader)).status_code == 403
        assert c.post("/memories/m1/derive", headers=bearer(writer)).status_code == 200
        assert c.delete("/memories/m1", headers=bearer(writer)).status_code == 403
        assert c.get("/tokens", headers=bearer(writer)).status_code == 403
        assert c.get("/tokens", headers=bearer(admin)).status_code == 200
        assert c.delete("/memories/m1", headers=bearer(admin)).status_code == 204
        assert c.get("/memories/m1", headers=bearer(admin)).status_code == 404


def test_public_routes_need_no_token(store: SQLiteStore) -> None:
    tokens.create(store, "reader")
    with client_for(store) as c:
        for path in (
            "/health",
            "/openapi.json",
            "/schema/memory-v1.json",
            "/ui/memories",
            "/ui/static/common.js",
            "/ui/memories/anything",
            "/docs",
        ):
            assert c.get(path).status_code == 200, path


def test_token_limited_to_memories(store: SQLiteStore) -> None:
    _, writer = tokens.create(store, "writer", group="lab")
    _, only_a = tokens.create(store, "reader", group="lab", memories=["a"])
    with client_for(store) as c:
        for mid in ("a", "b"):
            assert c.post("/memories", json=doc(mid), headers=bearer(writer)).status_code == 201
        assert c.get("/memories/a", headers=bearer(only_a)).status_code == 200
        r = c.get("/memories/b", headers=bearer(only_a))
        assert r.status_code == 403 and "outside the memories" in r.json()["detail"]
        assert c.get("/memories/b/events", headers=bearer(only_a)).status_code == 403
        assert [m["id"] for m in c.get("/memories", headers=bearer(only_a)).json()["items"]] == ["a"]
        rows = c.post("/query", json={"find": {"actions": {}}}, headers=bearer(only_a)).json()["rows"]
        assert {r["memory"] for r in rows} == {"a"}
        query_b = {"memory": "b", "find": {"actions": {}}}
        assert c.post("/query", json=query_b, headers=bearer(only_a)).status_code == 403
        for ghost in ({"memory": "ghost", "find": {"actions": {}}}, {"memory": "ghost", "find": {"events": {}}}):
            assert c.post("/query", json=ghost, headers=bearer(only_a)).status_code == 403, "a 404 would tell"
        assert c.get("/memories/ghost/events", headers=bearer(only_a)).status_code == 403
        sparql = {"memory": "b", "query": "ASK { ?s ?p ?o }"}
        assert c.post("/sparql", json=sparql, headers=bearer(only_a)).status_code == 403
        assert c.get("/analytics/errors?memory=b", headers=bearer(only_a)).status_code == 403


# ------------------------------------------------------------------ visibility
def test_private_to_the_group_unless_public(store: SQLiteStore) -> None:
    _, lab_writer = tokens.create(store, "writer", group="lab")
    _, lab_reader = tokens.create(store, "reader", group="lab")
    _, other = tokens.create(store, "reader")  # a group of its own
    _, other_writer = tokens.create(store, "writer", group="elsewhere")
    with client_for(store) as c:
        assert c.post("/memories", json=doc("priv"), headers=bearer(lab_writer)).status_code == 201
        assert c.post("/memories?visibility=public", json=doc("pub"), headers=bearer(lab_writer)).status_code == 201
        assert c.get("/memories/priv", headers=bearer(lab_reader)).json()["visibility"] == "private"
        r = c.get("/memories/priv", headers=bearer(other))
        assert r.status_code == 403 and "another group" in r.json()["detail"]
        assert c.get("/memories/pub", headers=bearer(other)).status_code == 200
        assert [m["id"] for m in c.get("/memories", headers=bearer(other)).json()["items"]] == ["pub"]
        # another group may read a public memory but not change it
        geometry = {"geometry": [], "contacts": []}
        r = c.post("/memories/pub/geometry?replace=true", json=geometry, headers=bearer(other_writer))
        assert r.status_code == 403
        assert c.post("/memories?replace=true", json=doc("pub"), headers=bearer(other_writer)).status_code == 403
        # the owner group makes it public; a replace keeps the visibility
        r = c.patch("/memories/priv", json={"visibility": "public"}, headers=bearer(lab_writer))
        assert r.status_code == 200 and r.json()["visibility"] == "public"
        assert c.post("/memories?replace=true", json=doc("priv"), headers=bearer(lab_writer)).status_code == 201
        assert c.get("/memories/priv", headers=bearer(other)).status_code == 200


def test_memories_stored_while_open_stay_readable(store: SQLiteStore) -> None:
    with client_for(store) as c:
        assert c.post("/memories", json=doc("legacy")).status_code == 201
    _, reader = tokens.create(store, "reader")
    with client_for(store) as c:
        assert c.get("/memories/legacy", headers=bearer(reader)).json()["visibility"] == "public"


# ------------------------------------------------------------------ revocation, CLI-made tokens
def test_revoked_token_is_refused_at_once(store: SQLiteStore) -> None:
    token, secret = tokens.create(store, "reader")
    tokens.create(store, "admin")
    with client_for(store) as c:
        assert c.get("/memories", headers=bearer(secret)).status_code == 200
        other = SQLiteStore(store.directory)  # another process's view of the same store
        try:
            assert tokens.revoke(other, token.id)
        finally:
            other.close()
        assert c.get("/memories", headers=bearer(secret)).status_code == 401


def test_tokens_over_rest(store: SQLiteStore) -> None:
    _, admin = tokens.create(store, "admin")
    with client_for(store) as c:
        r = c.post("/tokens", json={"role": "reader", "memories": ["a"], "name": "dash"}, headers=bearer(admin))
        assert r.status_code == 201
        made = r.json()
        assert made["token"].startswith("rm_") and made["memories"] == ["a"]
        listed = c.get("/tokens", headers=bearer(admin)).json()["items"]
        assert {t["id"] for t in listed} >= {made["id"]} and all("digest" not in t and "token" not in t for t in listed)
        assert c.get("/memories", headers=bearer(made["token"])).status_code == 200
        assert c.delete(f"/tokens/{made['id']}", headers=bearer(admin)).status_code == 204
        assert c.get("/memories", headers=bearer(made["token"])).status_code == 401
        assert c.delete(f"/tokens/{made['id']}", headers=bearer(admin)).json()["status"] == 404


def test_tokens_are_hashed_at_rest(store: SQLiteStore) -> None:
    _, secret = tokens.create(store, "admin")
    stored = json.dumps([store.get_doc(tokens.COLLECTION, n) for n in store.list_docs(tokens.COLLECTION)])
    secret_part = secret.split("_", 2)[2]  # `rm_<id>_<secret>`; the secret itself may hold `_`
    assert len(secret_part) >= 40 and secret not in stored and secret_part not in stored
    assert tokens.digest(secret) in stored


# ------------------------------------------------------------------ request guards
def test_bodies_need_a_declared_content_type(store: SQLiteStore) -> None:
    with client_for(store) as c:
        body = json.dumps(doc("m1"))
        r = c.post("/memories", content=body, headers={"Content-Type": "text/plain"})
        assert r.status_code == 415 and r.json()["errors"][0]["pointer"] == "/header/content-type"
        r = c.post("/memories", content=body, headers={"Content-Type": "application/x-www-form-urlencoded"})
        assert r.status_code == 415
        assert c.get("/memories").json()["total"] == 0  # nothing stored
        assert c.post("/memories", content=body, headers={"Content-Type": "application/json"}).status_code == 201
        query = {"memory": "m1", "query": "ASK { ?s ?p ?o }"}
        assert c.post("/sparql", content=json.dumps(query), headers={"Content-Type": "text/plain"}).status_code == 415


def test_foreign_pages_cannot_post(store: SQLiteStore) -> None:
    with client_for(store) as c:
        r = c.post("/memories", json=doc("m1"), headers={"Origin": "http://evil.example"})
        assert r.status_code == 403 and r.json()["errors"][0]["pointer"] == "/header/origin"
        assert c.delete("/memories/x", headers={"Origin": "http://evil.example"}).status_code == 403
        same = c.post("/memories", json=doc("m1"), headers={"Origin": "http://testserver"})
        assert same.status_code == 201
        assert c.get("/memories", headers={"Origin": "http://evil.example"}).status_code == 200  # reads: CORS


def test_preflight_free_bodies_a_type_cannot_refuse_are_refused_by_origin(store: SQLiteStore) -> None:
    """multipart/form-data (a cross-site form) needs no preflight and is a legitimate type here:
    the foreign (or `null`) `Origin` refuses it; a body without a type (a `Blob` fetch) is
    refused whatever its origin."""
    part = {"memory": ("m.json", json.dumps(doc("m1")), "application/json")}
    with client_for(store) as c:
        for origin in ("http://evil.example", "null"):
            assert c.post("/memories", files=part, headers={"Origin": origin}).status_code == 403
            r = c.post(
                "/memories", content=json.dumps(doc("m1")).encode(), headers={"Origin": origin, "Content-Type": ""}
            )
            assert r.status_code == 415  # no type at all: refused before the body is read
            assert c.post("/memories/m1/derive", headers={"Origin": origin}).status_code == 403
        assert c.get("/memories").json()["total"] == 0
        untyped = c.post("/memories", content=json.dumps(doc("m1")).encode(), headers={"Content-Type": ""})
        assert untyped.status_code == 415  # a body needs exactly one type, whoever sends it
        assert c.post("/memories?replace=true", files=part).status_code == 201


def test_cors_is_off_unless_configured(store: SQLiteStore) -> None:
    preflight = {"Origin": "http://dash.example", "Access-Control-Request-Method": "POST"}
    with client_for(store) as c:
        r = c.get("/memories", headers={"Origin": "http://dash.example"})
        assert "access-control-allow-origin" not in r.headers
        assert "access-control-allow-origin" not in c.options("/memories", headers=preflight).headers
    with client_for(store, cors_origins=["http://dash.example"]) as c:
        r = c.get("/memories", headers={"Origin": "http://dash.example"})
        assert r.headers["access-control-allow-origin"] == "http://dash.example"
        assert c.post("/memories", json=doc("m1"), headers={"Origin": "http://dash.example"}).status_code == 201


def test_rate_limit_per_token(store: SQLiteStore) -> None:
    _, a = tokens.create(store, "reader")
    _, b = tokens.create(store, "reader")
    with client_for(store, rate_limit=5) as c:
        codes = [c.get("/memories", headers=bearer(a)).status_code for _ in range(6)]
        assert codes == [200] * 5 + [429]
        r = c.get("/memories", headers=bearer(a))
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1 and r.json()["errors"]
        assert c.get("/memories", headers=bearer(b)).status_code == 200  # per token


# ------------------------------------------------------------------ every route is guarded
EXPECTED_PUBLIC = {"/health", "/schema/memory-v1.json", "/", "/docs", "/docs/oauth2-redirect", "/redoc"}


def test_every_route_declares_or_implies_a_role(store: SQLiteStore) -> None:
    """New routes get the role of their method unless they declare one; public ones are few."""
    app = create_app(Settings(), store)
    routes = api_routes(app)
    assert len(routes) > 30
    for route in routes:
        role = role_of(route)
        assert role in ("public", "reader", "writer", "admin"), route.path
        if role == PUBLIC:
            assert route.path_format in EXPECTED_PUBLIC or route.path_format.startswith("/ui"), route.path_format
        if "DELETE" in route.methods:
            assert role == "admin", route.path_format
        if route.path_format.startswith("/tokens"):
            assert role == "admin", route.path_format
    assert any(d.dependency.__name__ == "authorize" for d in app.router.dependencies)
    tokens.create(store, "reader")
    with TestClient(app) as c:  # and it is enforced on every non-public route
        for route in routes:
            if role_of(route) == PUBLIC:
                continue
            path = route.path_format.replace("{memory_id}", "m").replace("{name}", "n").replace("{token_id}", "t")
            for method in route.methods:
                assert c.request(method, path).status_code == 401, (method, path)


def test_openapi_declares_security_and_problems(store: SQLiteStore) -> None:
    with client_for(store) as c:
        spec = c.get("/openapi.json").json()
    assert spec["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    upload = spec["paths"]["/memories"]["post"]
    assert set(upload["requestBody"]["content"]) == {"application/json", "multipart/form-data"}
    for code in ("401", "403", "409", "413", "415", "422", "429"):
        assert "application/problem+json" in upload["responses"][code]["content"], code
    assert spec["paths"]["/health"]["get"]["security"] == []
    assert spec["paths"]["/memories/{memory_id}"]["delete"]["x-role"] == "admin"
    assert spec["paths"]["/query"]["post"]["x-role"] == "reader"
