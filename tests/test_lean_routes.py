"""Lean routes answer like FastAPI's own handler: the app-wide guards run (tokens, roles, unknown
query parameters), parameters are validated with the same pointers, and only routes of the lean
shape get the lean handler (the rest keep FastAPI's)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import pytest
from fastapi import APIRouter, Depends, FastAPI, Query, Request
from fastapi.testclient import TestClient
from starlette.responses import Response

from memories import tokens
from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory
from service.app import create_app
from service.auth import api_routes
from service.config import Settings
from service.lean import LeanRoute, served_lean
from service.routes import narrative, poses
from service.routing import add_routes
from tests.factories import memory_doc


@pytest.fixture()
def store(tmp_path: Path) -> Iterator[SQLiteStore]:
    s = SQLiteStore(tmp_path / "store")
    s.put_memory(parse_memory(memory_doc()), {})
    yield s
    s.close()


def route(router: APIRouter, path: str) -> LeanRoute:
    found = [r for r in router.routes if getattr(r, "path", None) == path]
    assert len(found) == 1 and isinstance(found[0], LeanRoute)
    return found[0]


def pointers(r: Any) -> list[str]:
    assert r.headers["content-type"].startswith("application/problem+json"), r.text
    return [e["pointer"] for e in r.json()["errors"]]


def served(app: FastAPI, path: str) -> Any:
    """The route the app serves `path` with (as `service.auth.api_routes` lists it)."""
    found = [rc for rc in api_routes(app) if rc.path_format == path]
    assert len(found) == 1
    return found[0]


def test_the_pose_and_listing_routes_are_lean(store: SQLiteStore) -> None:
    route(poses.router, "/memories/{memory_id}/pose")
    route(narrative.router, "/memories/{memory_id}/events")
    app = create_app(Settings(), store)
    assert served_lean(served(app, "/memories/{memory_id}/pose"))
    assert served_lean(served(app, "/memories/{memory_id}/events"))
    with TestClient(app) as c:
        assert c.get("/memories/mem-1/pose", params={"frame": "base_link", "at": 6.0}).status_code == 200
        assert c.get("/memories/mem-1/events", params={"limit": 2}).json()["limit"] == 2


@pytest.mark.parametrize(
    ("params", "status", "pointer"),
    [
        ({"at": 6.0}, 422, "/query/frame"),  # missing
        ({"frame": "base_link", "at": "soon"}, 422, "/query/at"),  # not a time
        ({"frame": "base_link", "at": 6.0, "interpolation": "cubic"}, 422, "/query/interpolation"),
        ({"frame": "base_link", "at": 6.0, "frame_id": "x"}, 422, "/query/frame_id"),  # unknown parameter
        ({"frame": "nowhere", "at": 6.0}, 404, "/query/frame"),  # the route's own refusal
    ],
)
def test_lean_refusals_point_at_the_parameter(store: SQLiteStore, params: dict, status: int, pointer: str) -> None:
    with TestClient(create_app(Settings(), store)) as c:
        r = c.get("/memories/mem-1/pose", params=params)
    assert r.status_code == status and pointers(r) == [pointer]
    assert r.headers["x-request-id"]


def test_lean_routes_keep_the_guards(store: SQLiteStore) -> None:
    _, reader = tokens.create(store, "reader", memories=["other"])
    _, everything = tokens.create(store, "reader")
    query = {"frame": "base_link", "at": 6.0}
    with TestClient(create_app(Settings(), store)) as c:
        assert c.get("/memories/mem-1/pose", params=query).status_code == 401
        bad = c.get("/memories/mem-1/pose", params=query, headers={"Authorization": "Bearer rm_nope_x"})
        assert bad.status_code == 401
        # a token scoped to another memory does not see this one (the scoped store of the caller)
        scoped = c.get("/memories/mem-1/pose", params=query, headers={"Authorization": f"Bearer {reader}"})
        assert scoped.status_code in (403, 404)
        full = c.get("/memories/mem-1/pose", params=query, headers={"Authorization": f"Bearer {everything}"})
        assert full.status_code == 200 and full.json()["frame"] == "base_link"


def test_rate_limit_holds_on_lean_routes(store: SQLiteStore) -> None:
    with TestClient(create_app(Settings(rate_limit=3), store)) as c:
        codes = [c.get("/memories/mem-1/events").status_code for _ in range(5)]
    assert codes[:3] == [200, 200, 200] and codes[3] == 429


# ------------------------------------------------------------------ which shapes are lean
async def guard(request: Request) -> None:
    request.state.guarded = True


async def guard_with_a_parameter(request: Request, token: str | None = None) -> None:
    request.state.guarded = True


def app_of(endpoint: Any, *deps: Any, flat: bool = False) -> FastAPI:
    """An app serving one lean-declared route behind `deps`: its router included as FastAPI
    includes routers, or (`flat`) its routes declared on the app's router (`service.routing`)."""
    router = APIRouter(route_class=LeanRoute)
    router.add_api_route("/items/{item}", endpoint, methods=["GET"])
    app = FastAPI(dependencies=[Depends(d) for d in deps])
    if flat:
        assert add_routes(app, router)
    else:
        app.include_router(router)
    return app


async def lean_endpoint(item: str, request: Request, n: Annotated[int, Query(ge=1)] = 1) -> Response:
    assert request.state.guarded
    return Response(f"{item}x{n}".encode())


async def listed(item: str, request: Request, tags: Annotated[list[str] | None, Query()] = None) -> Response:
    return Response(",".join(tags or []).encode())


async def plain_answer(item: str, request: Request) -> dict[str, str]:
    return {"item": item}


def sync_endpoint(item: str, request: Request) -> Response:
    return Response(item.encode())


@pytest.mark.parametrize("flat", [False, True], ids=["included", "flat"])
@pytest.mark.parametrize(
    ("endpoint", "dep", "lean", "query", "body"),
    [
        (lean_endpoint, guard, True, "n=3", b"ax3"),
        (lean_endpoint, guard_with_a_parameter, False, "n=3", b"ax3"),  # the guard reads a parameter
        (listed, guard, False, "tags=a&tags=b", b"a,b"),  # a repeated parameter
        (plain_answer, guard, False, "", b'{"item":"a"}'),  # FastAPI encodes the answer
        (sync_endpoint, guard, False, "", b"a"),  # runs on the thread pool
    ],
)
def test_only_lean_shapes_get_the_lean_handler(
    endpoint: Any, dep: Any, lean: bool, query: str, body: bytes, flat: bool
) -> None:
    app = app_of(endpoint, dep, flat=flat)
    with TestClient(app) as c:
        r = c.get(f"/items/a?{query}")
        assert r.status_code == 200 and r.content == body
        if endpoint is lean_endpoint:
            invalid = c.get("/items/a?n=0")
            assert invalid.status_code == 422 and invalid.json()["detail"][0]["loc"] == ["query", "n"]
    # an included router is served by FastAPI's handler: only a route's own build is lean
    assert served_lean(served(app, "/items/{item}")) is (lean and flat)


async def keyword_guard(*, request: Request) -> None:
    request.state.guarded = True


def test_a_guard_taking_the_request_by_keyword_only_is_called_so() -> None:
    app = app_of(lean_endpoint, keyword_guard, flat=True)
    with TestClient(app) as c:
        assert c.get("/items/a?n=2").content == b"ax2"
    assert served_lean(served(app, "/items/{item}"))
