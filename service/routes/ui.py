"""Dashboards under `/ui/`: Jinja2 page shells, plain-JS behaviour, a Plotly built for them.

Pages are thin server-rendered shells, public like their static files: the data behind them is
fetched by their scripts with the token the login form keeps in the tab's session storage
(`common.js`). Their scripts fetch the REST API (`/memories`,
`/analytics/*`, the pose, ESEC, agreement and query endpoints). `service/static/` is served by
Starlette's `StaticFiles`, gzipped by Starlette's `GZipMiddleware`. Nothing is fetched from the
internet: Plotly is what `make install` builds from the npm release of plotly.js with only the
trace types the pages draw (`service/plotly_bundle/`), as ES modules under `/ui/static/vendor/`:
`plotly.js` with the 2-D traces (1.5 MB with its chunk, 0.47 MB gzipped), `plotly-3d.js` adding
the 3-D ones when a scene is drawn; each file compressed once per process. The full bundle
(4.8 MB) took a cold browser 0.9 s to evaluate, the 2-D modules take 0.13 s.

Caching: pages name every static file with its content hash (`asset` in the templates:
`/ui/static/app.css?v=<hash>`). A request that names the current hash is answered as immutable
for a year, so a returning browser neither downloads nor revalidates it and keeps V8's compiled
code; any other request (no or an old hash) must revalidate (ETag), so an upgrade never runs
stale scripts.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from functools import cache
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from starlette.middleware.gzip import GZipMiddleware
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

from service import compression
from service.auth import PUBLIC, ROLE_KEY, token_table
from service.deps import require_memory
from service.params import comma_list
from service.problems import Problem

log = logging.getLogger(__name__)

router = APIRouter(prefix="/ui", tags=["ui"], include_in_schema=False)

HERE = Path(__file__).resolve().parent.parent
STATIC = HERE / "static"
templates = Jinja2Templates(directory=str(HERE / "templates"))

#: nav entries: (path, label)
NAV = (
    ("/ui/memories", "Memories"),
    ("/ui/errors", "Errors"),
    ("/ui/reasoning", "Reasoning"),
    ("/ui/summary", "Summary"),
    ("/ui/query", "Query"),
)


#: built by `make install` (service/plotly_bundle/build.js): ES modules and their manifest
VENDOR = HERE / "plotly_bundle" / "dist"
#: esbuild names the shared chunks by their content hash: immutable under any URL
CHUNK = re.compile(r"vendor/chunk-[A-Z0-9]{8}\.js")
NOT_BUILT = "Plotly was not built: `make install` builds it (service/plotly_bundle)"


@cache
def _manifest(mtime_ns: int) -> dict[str, Any]:
    return json.loads((VENDOR / "manifest.json").read_text())


def vendor_manifest() -> dict[str, Any]:
    """Plotly's modules (`dist/manifest.json`): per bundle its file and the chunks it imports."""
    path = VENDOR / "manifest.json"
    if not path.is_file():
        raise Problem(404, "Plotly bundle missing", NOT_BUILT)
    return _manifest(path.stat().st_mtime_ns)


def vendor_files() -> set[str]:
    """Every file of the Plotly build a page may load."""
    bundles = vendor_manifest()["bundles"].values()
    return {b["file"] for b in bundles} | {i for b in bundles for i in b["imports"]}


def plotly_preloads(bundle: str = "plotly") -> list[str]:
    """URLs a page preloads to have `bundle` ready: the entry by its hash, its chunks by their
    own names (the URLs the entry imports them by, so the browser fetches each once)."""
    try:
        entry = vendor_manifest()["bundles"][bundle]
    except Problem:
        log.error(NOT_BUILT)
        return []
    return [asset(f"vendor/{entry['file']}")] + [f"/ui/static/vendor/{name}" for name in entry["imports"]]


IMMUTABLE = "public, max-age=31536000, immutable"
REVALIDATE = "no-cache"


def asset_path(name: str) -> Path:
    return VENDOR / name.removeprefix("vendor/") if name.startswith("vendor/") else STATIC / name


@cache
def _digest(path: Path, mtime_ns: int) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def asset_version(name: str) -> str:
    """The content hash of a static file (recomputed when the file changes); "missing" for a
    vendor file not built (its route answers 404 saying so)."""
    path = asset_path(name)
    if name.startswith("vendor/") and not path.is_file():
        log.error(NOT_BUILT)
        return "missing"
    return _digest(path, path.stat().st_mtime_ns)


def asset(name: str) -> str:
    """URL of a static file under /ui/static, named by its content hash (for the templates)."""
    return f"/ui/static/{name}?v={asset_version(name)}"


def cache_control(name: str, query_string: bytes) -> str:
    """Immutable when the request names the file's current hash, else revalidate."""
    if CHUNK.fullmatch(name):
        return IMMUTABLE
    named = parse_qs(query_string.decode("latin-1")).get("v", [""])[0]
    return IMMUTABLE if named == asset_version(name) else REVALIDATE


templates.env.globals["asset"] = asset
templates.env.globals["plotly_preloads"] = plotly_preloads


def page(request: Request, template: str, title: str, **context: Any) -> HTMLResponse:
    memory = ",".join(comma_list(request.query_params.getlist("memory")))
    return templates.TemplateResponse(
        request, template, {"title": title, "nav": NAV, "path": request.url.path, "memory": memory, **context}
    )


@router.get("", response_class=RedirectResponse)
@router.get("/", response_class=RedirectResponse)
def index() -> RedirectResponse:
    return RedirectResponse("/ui/memories", status_code=307)


@router.get("/memories", response_class=HTMLResponse)
def memories_page(request: Request) -> HTMLResponse:
    return page(request, "memories.html", "Memories")


@router.get("/errors", response_class=HTMLResponse)
def errors_page(request: Request) -> HTMLResponse:
    return page(request, "matrix.html", "Action × error co-occurrence", kind="errors")


@router.get("/reasoning", response_class=HTMLResponse)
def reasoning_page(request: Request) -> HTMLResponse:
    return page(request, "matrix.html", "Action × reasoning task", kind="reasoning")


@router.get("/summary", response_class=HTMLResponse)
def summary_page(request: Request) -> HTMLResponse:
    return page(request, "summary.html", "Time and frequency")


@router.get("/query", response_class=HTMLResponse)
def query_page(request: Request) -> HTMLResponse:
    return page(request, "query.html", "Query console")


@router.get("/memories/{memory_id}", response_class=HTMLResponse)
def memory_page(request: Request, memory_id: str) -> HTMLResponse:
    """Named by the memory while authentication is off; with it on, the page cannot read the
    memory before the login form ran, so it shows the id and its script fills in the rest."""
    if not token_table(request).current():
        head = require_memory(request.app.state.store, memory_id)
        return page(request, "memory.html", head.get("name") or memory_id, memory_id=memory_id)
    return page(request, "memory.html", memory_id, memory_id=memory_id)


@cache
def vendor_gzipped(path: Path, mtime_ns: int) -> bytes:
    """A Plotly file gzipped, once per process and version (GZipMiddleware would redo it per request)."""
    return compression.compress(path.read_bytes())


@router.get("/static/vendor/{name}")
def vendor_js(request: Request, name: str) -> Response:
    """Plotly's modules (see the module docstring), with the static files' caching rules."""
    if name not in vendor_files():
        raise Problem(404, "Not found", f"no file {name} in the Plotly build")
    path = VENDOR / name
    headers = {
        "Cache-Control": cache_control(f"vendor/{name}", request.scope["query_string"]),
        "ETag": f'"{asset_version(f"vendor/{name}")}"',
        "Vary": "Accept-Encoding",
    }
    if request.headers.get("if-none-match") == headers["ETag"]:
        return Response(status_code=304, headers=headers)
    if compression.accepts_gzip(request):
        body = vendor_gzipped(path, path.stat().st_mtime_ns)
        return Response(body, media_type="text/javascript", headers={**headers, "Content-Encoding": "gzip"})
    return FileResponse(path, media_type="text/javascript", headers=headers)


class HashCached(StaticFiles):
    """`StaticFiles` answering immutable for the current content hash, revalidate (ETag) otherwise."""

    def file_response(self, full_path: Any, stat_result: Any, scope: Scope, status_code: int = 200) -> Any:
        response = super().file_response(full_path, stat_result, scope, status_code)
        name = Path(full_path).resolve().relative_to(STATIC.resolve()).as_posix()
        response.headers["Cache-Control"] = cache_control(name, scope.get("query_string", b""))
        return response


#: mounted by `service.app.create_app` at `/ui/static` (after this router, so the vendor route wins)
static_files = GZipMiddleware(HashCached(directory=STATIC), minimum_size=1024)


# every page shell is public (see the module docstring); /ui/static is a mount, outside the guard
for _route in router.routes:
    _route.openapi_extra = {**(getattr(_route, "openapi_extra", None) or {}), ROLE_KEY: PUBLIC}
