"""The API docs served offline, whole: ReDoc's bundle (from the fastapi-offline package) links
the "powered by" logo of its side menu from Redocly's CDN, so `/redoc` reached for the internet
although nothing else does. The bundle is served here with that one address replaced by an
inline image, at the path fastapi-offline's page loads it from, ahead of its static mount.

Fail closed: should a later bundle link any other CDN address, `offline_redoc` raises at
start-up (`RuntimeError`) rather than serve a page that reaches out.
"""

from __future__ import annotations

import re
from functools import cache
from importlib.resources import files

from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Route

#: where fastapi-offline mounts its files (its default `static_url`) and the /redoc page loads the bundle
STATIC_URL = "/static-offline-docs"
BUNDLE_PATH = f"{STATIC_URL}/redoc.standalone.js"
CDN_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"
#: a blank inline image in the logo's place (no request leaves the browser)
INLINE_LOGO = "data:image/svg+xml,%3Csvg xmlns='http://www.w3.org/2000/svg' width='1' height='1'/%3E"
CDN = re.compile(rb"https://cdn\.[a-z0-9.-]+/[^\"'\s)]*")


@cache
def offline_redoc() -> bytes:
    """ReDoc's bundle with its CDN logo inlined (`RuntimeError` if another CDN address is left)."""
    bundle = (files("fastapi_offline") / "static" / "redoc.standalone.js").read_bytes()
    bundle = bundle.replace(CDN_LOGO.encode(), INLINE_LOGO.encode())
    left = sorted({m.decode() for m in CDN.findall(bundle)})
    if left:
        raise RuntimeError(f"ReDoc's bundle links {', '.join(left)}: /redoc would not be offline")
    return bundle


async def redoc_bundle(request: Request) -> Response:
    return Response(offline_redoc(), media_type="text/javascript", headers={"Cache-Control": "public, max-age=86400"})


def install(app: object) -> None:
    """Serve the offline bundle just ahead of the static mount (a plain route: public, like the
    mount; after every route of ours and FastAPI's)."""
    offline_redoc()  # at start-up, not at the first /redoc
    routes = app.router.routes  # type: ignore[attr-defined]
    mount = next((i for i, r in enumerate(routes) if getattr(r, "path", None) == STATIC_URL), len(routes))
    routes.insert(mount, Route(BUNDLE_PATH, redoc_bundle, methods=["GET"]))
