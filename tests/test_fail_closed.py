"""Fail closed: the service reads no private name of FastAPI, Starlette or uvicorn, and what it
does rely on of their internals (a route's `Dependant`, uvicorn's httptools protocol, CPython's
`PyThreadState_SetAsyncExc`) is checked at start-up. Each is hidden here in turn: the service
then refuses to start, or still answers 401 without a token; it never serves unguarded."""

from __future__ import annotations

import ast
import ctypes
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Annotated

import pytest
import uvicorn.protocols.http.httptools_impl as httptools_impl
from fastapi import APIRouter, Depends, FastAPI, HTTPException, Query, Request
from fastapi.testclient import TestClient
from pydantic import BaseModel
from starlette.responses import Response
from typer.testing import CliRunner

from memories import tokens
from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory
from service import interrupt, lean, timeouts
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from service.lean import LeanRoute, LeanUnsupported, served_lean
from service.routing import add_routes
from tests.factories import memory_doc

ROOT = Path(__file__).resolve().parents[1]
FRAMEWORKS = ("fastapi", "starlette", "uvicorn")
LEAN_PATHS = ("/memories/mem-1/pose?frame=base_link&at=6.0", "/memories/mem-1/events")


@pytest.fixture()
def store(tmp_path: Path) -> Iterator[SQLiteStore]:
    s = SQLiteStore(tmp_path / "store")
    s.put_memory(parse_memory(memory_doc()), {})
    tokens.create(s, "reader")  # a token exists: authentication is on
    yield s
    s.close()


def private_names(source: str) -> list[str]:
    """Private names of the web frameworks a module reads: `from fastapi._compat import ...`,
    `import starlette._utils`, `routing._hook` on an imported framework module, or
    `getattr(module, "_hook")`."""
    tree = ast.parse(source)
    modules: set[str] = set()  # local names bound to framework modules
    found: list[str] = []

    def private(dotted: str) -> bool:
        return any(part.startswith("_") for part in dotted.split("."))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in FRAMEWORKS:
                    modules.add((a.asname or a.name).split(".")[0])
                    if private(a.name):
                        found.append(a.name)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in FRAMEWORKS:
            if private(node.module):
                found.append(node.module)
            for a in node.names:
                if a.name.startswith("_"):
                    found.append(f"{node.module}.{a.name}")
                modules.add(a.asname or a.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules:
            if node.attr.startswith("_") and not node.attr.startswith("__"):
                found.append(f"{node.value.id}.{node.attr}")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "getattr":
            target, *rest = node.args
            name = rest[0] if rest else None
            if isinstance(target, ast.Name) and target.id in modules and isinstance(name, ast.Constant):
                if str(name.value).startswith("_"):
                    found.append(f"{target.id}.{name.value}")
    return found


def test_the_detector_finds_the_private_names_it_looks_for() -> None:
    source = (
        "from fastapi import routing\nfrom fastapi._compat import x\nimport starlette._utils\n"
        "a = routing._effective_route_context_var\nb = getattr(routing, '_hook', None)\n"
    )
    assert private_names(source) == [
        "fastapi._compat",
        "starlette._utils",
        "routing._effective_route_context_var",
        "routing._hook",
    ]


def test_the_service_reads_no_private_name_of_its_web_framework() -> None:
    found = {
        str(p.relative_to(ROOT)): names
        for p in sorted((ROOT / "service").rglob("*.py"))
        if (names := private_names(p.read_text()))
    }
    assert found == {}


def guarded_lean_app(flat: bool) -> FastAPI:
    """A lean route behind an app-wide 401 guard, declared on the app's router (`flat`) or
    included as FastAPI includes routers."""

    async def needs_token(request: Request) -> None:
        if request.headers.get("authorization") != "Bearer ok":
            raise HTTPException(401, "no token")

    async def secret(item: str, request: Request) -> Response:
        return Response(f"secret {item}".encode())

    router = APIRouter(route_class=LeanRoute)
    router.add_api_route("/items/{item}", secret, methods=["GET"])
    app = FastAPI(dependencies=[Depends(needs_token)])
    if flat:
        add_routes(app, router)
    else:
        app.include_router(router)
    return app


@pytest.mark.parametrize("flat", [True, False], ids=["flat", "included"])
def test_a_lean_route_keeps_the_app_wide_guard(flat: bool) -> None:
    with TestClient(guarded_lean_app(flat)) as c:
        assert c.get("/items/a").status_code == 401
        ok = c.get("/items/a", headers={"Authorization": "Bearer ok"})
        assert ok.status_code == 200 and ok.content == b"secret a"


@pytest.mark.parametrize("flat", [True, False], ids=["flat", "included"])
def test_lean_routes_need_no_private_fastapi_module(monkeypatch: pytest.MonkeyPatch, flat: bool) -> None:
    """With `fastapi._compat` (read by an earlier version of the lean routes) unimportable, a
    lean route still builds and still answers 401 without a token."""
    monkeypatch.setitem(sys.modules, "fastapi._compat", None)
    with pytest.raises(ImportError):
        __import__("fastapi._compat")
    with TestClient(guarded_lean_app(flat)) as c:
        assert c.get("/items/a").status_code == 401


def test_the_service_answers_401_on_its_lean_routes_without_a_token(store: SQLiteStore) -> None:
    with TestClient(create_app(Settings(), store)) as c:
        for path in LEAN_PATHS:
            assert c.get(path).status_code == 401, path


def test_a_fastapi_lacking_what_lean_routes_read_refuses_to_start(
    store: SQLiteStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A FastAPI whose `Dependant` lacks a field the lean handler reads (simulated: one more
    field asked for than any FastAPI has) fails at `create_app`, not at the first request."""
    monkeypatch.setattr(lean, "DEPENDANT_FIELDS", (*lean.DEPENDANT_FIELDS, "parameters_of_a_later_fastapi"))
    with pytest.raises(LeanUnsupported, match="parameters_of_a_later_fastapi"):
        create_app(Settings(), store)
    fields = {name: [] for name in lean.DEPENDANT_FIELDS}
    fields["path_params"] = [SimpleNamespace(name="x", alias="x", field_info=None)]  # no `validate`
    with pytest.raises(LeanUnsupported, match="field.validate"):
        lean.check_fastapi(SimpleNamespace(**fields))


def test_hidden_uvicorn_protocol_makes_serve_refuse_to_start(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, timeouts.UVICORN_PROTOCOL[0], None)
    with pytest.raises(timeouts.ProtocolUnsupported, match="ROBOMEMORY_HEADER_TIMEOUT"):
        timeouts.header_timeout_protocol(5)
    started: list[object] = []
    monkeypatch.setattr("uvicorn.run", lambda *a, **k: started.append(a))
    out = CliRunner().invoke(cli, ["serve", "--store", str(tmp_path / "store")])
    assert out.exit_code != 0 and isinstance(out.exception, timeouts.ProtocolUnsupported)
    assert started == []  # never served
    out = CliRunner().invoke(cli, ["serve", "--store", str(tmp_path / "store"), "--workers", "2"])
    assert isinstance(out.exception, timeouts.ProtocolUnsupported) and started == []


def test_an_uvicorn_protocol_without_the_callbacks_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    assert timeouts.header_timeout_protocol(5).header_timeout == 5  # the installed uvicorn has them
    monkeypatch.delattr(httptools_impl.HttpToolsProtocol, "on_headers_complete")
    with pytest.raises(timeouts.ProtocolUnsupported, match="on_headers_complete"):
        timeouts.header_timeout_protocol(5)


def test_no_async_exception_api_makes_the_service_refuse_to_start(
    store: SQLiteStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(ctypes, "pythonapi", SimpleNamespace())
    with pytest.raises(interrupt.InterruptUnsupported, match=interrupt.ASYNC_EXC):
        create_app(Settings(), store)


# ------------------------------------------------------------------ what behaves as in FastAPI
class Page(BaseModel):
    offset: int = 0
    limit: int = 10


async def paged(item: str, request: Request, page: Annotated[Page, Query()]) -> Response:
    return Response(f"{item}:{page.offset}:{page.limit}".encode())


async def open_guard(request: Request) -> None:
    return None


def one_route_app(endpoint: object, route_class: type, guard: object = open_guard) -> tuple[FastAPI, object]:
    """An app with one route of `route_class` declared on its router behind `guard`; the route."""
    router = APIRouter(route_class=route_class)
    router.add_api_route("/items/{item}", endpoint, methods=["GET"])  # type: ignore[arg-type]
    app = FastAPI(dependencies=[Depends(guard)])
    (route,) = add_routes(app, router)
    return app, route


def test_a_query_parameter_model_answers_as_in_fastapi() -> None:
    from fastapi.routing import APIRoute

    answers = {}
    for cls in (APIRoute, LeanRoute):
        app, route = one_route_app(paged, cls)
        with TestClient(app) as c:
            answers[cls.__name__] = [
                (r.status_code, r.content) for r in (c.get("/items/a?offset=2&limit=3"), c.get("/items/a?limit=x"))
            ]
        assert isinstance(route, cls) and not served_lean(route)  # a model is FastAPI's to read
    assert answers["LeanRoute"][0] == (200, b"a:2:3")
    assert [s for s, _ in answers["LeanRoute"]] == [s for s, _ in answers["APIRoute"]] == [200, 422]


def test_dependency_overrides_reach_lean_routes() -> None:
    async def refuse(request: Request) -> None:
        raise HTTPException(401, "refused")

    async def item(item: str, request: Request) -> Response:
        return Response(item.encode())

    app, route = one_route_app(item, LeanRoute, guard=refuse)
    assert served_lean(route)
    with TestClient(app) as c:
        assert c.get("/items/a").status_code == 401
        app.dependency_overrides[refuse] = open_guard
        assert c.get("/items/a").content == b"a"
        app.dependency_overrides.clear()
        assert c.get("/items/a").status_code == 401
