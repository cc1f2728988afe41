"""The FastAPI application: settings -> store -> guards -> routers."""

from __future__ import annotations

import importlib
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.routing import APIRoute
from fastapi_offline import FastAPIOffline

from memories import scratch
from memories.store.base import Store
from service import docs_offline, openapi, problems
from service.auth import PUBLIC, authorize, role
from service.body import BodyGuard
from service.config import Settings
from service.interrupt import require_async_exc
from service.request_id import RequestId
from service.routes import ui
from service.routing import add_routes, ours_first
from service.state import close_sparql
from service.strict_params import reject_unknown_params
from service.tables import Tables

#: routers by module; each exports `router`. Add a resource by adding its module here.
#: A request is matched against the routes in this order, one by one (`service.routing`): the hot
#: read paths (poses, listings, queries) come first; no two routers' paths overlap, so order is
#: only speed.
ROUTERS = (
    "service.routes.poses",
    "service.routes.narrative",
    "service.routes.query",
    "service.routes.health",
    "service.routes.memories",
    "service.routes.agreement",
    "service.routes.knowledge",
    "service.routes.analytics",
    "service.routes.geometry",
    "service.routes.esec",
    "service.routes.relations",
    "service.routes.affordances",
    "service.routes.tokens",
    "service.routes.ui",
)


#: where fastapi-offline serves the API docs (as API routes of the app, not FastAPI's own)
DOCS = ("/docs", "/docs/oauth2-redirect", "/redoc")


def public_docs(app: FastAPI, docs: tuple[str, ...] = DOCS) -> None:
    """The API docs are public, like the spec they show."""
    for route in app.routes:
        if isinstance(route, APIRoute) and route.path in docs:
            route.openapi_extra = role(PUBLIC, route.openapi_extra)


def create_app(settings: Settings | None = None, store: Store | None = None) -> FastAPI:
    settings = settings or Settings()
    scratch.sweep()  # what imports killed mid-way (kill -9, OOM) left in the temp directory
    require_async_exc()  # fail closed: no service whose query time limit cannot stop a query

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        yield
        close_sparql(app)
        if store is None:
            app.state.store.close()

    # /docs and /redoc with Swagger UI and ReDoc served from the fastapi-offline package: no CDN,
    # so the API docs work on a lab network without internet
    app = FastAPIOffline(
        title="robomemory",
        description="Knowledge base for robot episodic memories: force events, poses, spatial relations, queries.",
        version="0.1.0",
        lifespan=lifespan,
        # every route: origin, caller (token and role), content type, rate (see service.auth); then
        # no query parameter the route does not declare (service.strict_params)
        dependencies=[Depends(authorize), Depends(reject_unknown_params)],
    )
    app.state.settings = settings
    if store is None:
        from memories.store import open_store

        store_obj = open_store(settings.store_url())
    else:
        store_obj = store
    app.state.store = store_obj
    problems.install(app)
    ours = []
    for name in ROUTERS:
        router = importlib.import_module(name).router
        openapi.document_bodies(router.routes)
        ours += add_routes(app, router)
    ours_first(app, ours)  # see service.routing
    app.add_middleware(Tables)
    app.mount("/ui/static", ui.static_files, name="static")
    public_docs(app)
    docs_offline.install(app)  # /redoc's bundle without its CDN logo
    openapi.install(app)
    app.add_middleware(BodyGuard, limit=settings.max_body, json_limit=settings.max_json, seconds=settings.body_timeout)
    if settings.cors_origins:  # off unless configured: browsers then refuse cross-origin reads
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "PATCH", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "X-Request-ID"],
            expose_headers=["X-Request-ID", "Retry-After", "Location"],
        )
    app.add_middleware(RequestId)  # outermost: its id is in every line and problem below it
    return app


def worker_app() -> FastAPI:
    """The app of one of several server processes (`robomemory serve --workers N`): each worker
    reads its settings from the environment, configures logging and opens the store itself.
    Processes share nothing but the store; every cache is keyed by the store's revisions."""
    from service import logs

    settings = Settings()
    logs.configure(settings.log_level, settings.log_json)
    return create_app(settings)
