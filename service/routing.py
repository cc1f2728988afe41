"""The app's route table: every router's routes on the app's own router, ahead of FastAPI's.

FastAPI keeps an included router as one entry of the app's table, matched per request twice
(once to find it, once more inside it to pick the route), each candidate with its own scope
bookkeeping; its own routes (`/openapi.json`, `/docs`, ...) are added first and so are tried
first. For a warm pose lookup that matching cost more than the lookup. So the routers' routes
are added to the app's router as FastAPI adds any route of its own (`add_api_route`, with the
app-wide dependencies, tags and responses merged in the same way), each once, and they come first:
a request is matched against one flat list, the hot read paths (listed first in
`service.app.ROUTERS`) after a handful of tries.

No path of ours overlaps FastAPI's docs or the mounts, so the order changes nothing but speed.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, TypeVar

from fastapi import FastAPI
from fastapi.routing import APIRoute, APIRouter

T = TypeVar("T")

#: what `add_api_route` takes beyond the path and the endpoint, each read off the route by name
_COPIED = tuple(
    name
    for name in inspect.signature(APIRouter.add_api_route).parameters
    if name not in ("self", "path", "endpoint", "route_class_override")
)


def route_options(route: APIRoute) -> dict[str, Any]:
    """The keyword arguments that declare `route` again (everything `add_api_route` takes)."""
    missing = [name for name in _COPIED if not hasattr(route, name)]
    assert not missing, f"{route.path}: FastAPI's routes no longer keep {missing}"
    return {name: getattr(route, name) for name in _COPIED}


def flat(router: APIRouter) -> bool:
    """Whether the router is only API routes (no mounts, websockets, nested routers, startup or
    shutdown handlers, lifespan): what `add_routes` can declare again one by one."""
    plain_life = type(router.lifespan_context) is type(APIRouter().lifespan_context)  # FastAPI's default
    hooks = router.on_startup or router.on_shutdown
    return plain_life and not hooks and all(isinstance(r, APIRoute) for r in router.routes)


def add_routes(app: FastAPI, router: APIRouter) -> list[APIRoute]:
    """Declare the router's routes on the app's router (of the route's own class), in order; the
    routes added. Any other router is included as FastAPI includes it (none added)."""
    if not flat(router):
        app.include_router(router)
        return []
    before = len(app.router.routes)
    for route in router.routes:
        app.router.add_api_route(route.path, route.endpoint, route_class_override=type(route), **route_options(route))
    return app.router.routes[before:]  # type: ignore[return-value]


def ours_first(app: FastAPI, ours: list[Any]) -> None:
    """The app's table with `ours` first, in their order, then the rest (FastAPI's docs and spec,
    mounts) as they were."""
    kept = {id(r) for r in ours}
    app.router.routes[:] = [*ours, *(r for r in app.router.routes if id(r) not in kept)]


def allowed_methods(routes: list[Any], scope: Any) -> list[str]:
    """Every method some route of the table answers at the request's path (for a 405's `Allow`):
    a path is often several routes, one per method, and Starlette names only the first's."""
    from starlette.routing import Match

    methods: set[str] = set()
    for route in routes:
        route_methods = getattr(route, "methods", None)
        if not route_methods:
            continue
        match, _ = route.matches({**scope, "type": "http"})
        if match in (Match.FULL, Match.PARTIAL):
            methods |= set(route_methods)
    return sorted(methods)


def per_route(route: Any, name: str, build: Callable[[Any], T]) -> T:
    """`build(route)`, worked out once per route and kept on it as attribute `name` (what a
    guard needs of a route does not change while the app runs); anything that cannot keep it (no
    route) is built every time."""
    kept = getattr(route, "__dict__", None)
    if kept is None:
        return build(route)
    if name not in kept:
        kept[name] = build(route)
    return kept[name]  # type: ignore[no-any-return]
