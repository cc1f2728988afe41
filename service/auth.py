"""Who is calling and what the route lets them do: bearer tokens, roles, and the request guards.

Every route declares the role it needs in its OpenAPI operation (`x-role`: `public`, `reader`,
`writer`, `admin`); a route that declares none needs the role its method implies (GET: reader,
POST/PUT/PATCH: writer, DELETE: admin), so a route added later is guarded without a line of
its own. `authorize` runs before every route (an app-wide dependency) and, in this order:

1. refuses a state-changing request from a foreign browser page (an `Origin` that is neither
   the server's own nor a configured CORS origin): without preflight a cross-site form could
   still POST;
2. finds the caller: while the store holds no token, authentication is off and the caller is
   the (local) client, provided the request names this machine (`Host`: a loopback name or one
   in `ROBOMEMORY_ALLOWED_HOSTS`, else 421: a DNS-rebinding page reaches 127.0.0.1 through a
   name of its own, and builds the "own origin" from it); otherwise the bearer token, 401
   without a valid one, 403 when its role is too low;
3. refuses a body whose content type the route does not declare (415): `text/plain` is how a
   cross-site page sends a body without preflight (a body without exactly one content type is
   refused before it is read, by `service.body`);
4. counts the request against the caller's per-minute budget (429 with `Retry-After`).

The caller is `request.state.caller`; `service.deps.get_store` hands routes the store as that
caller may see it (`memories.store.scoped.ScopedStore`).
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from fastapi import FastAPI, Request, routing
from fastapi.routing import APIRoute

from memories.store.base import Access
from memories.store.scoped import Grant
from memories.tokens import ROLES, Token, TokenTable
from service.problems import Problem
from service.ratelimit import RateLimiter
from service.routing import per_route
from service.state import app_state

ROLE_KEY = "x-role"
PUBLIC = "public"
BY_METHOD = {"GET": "reader", "HEAD": "reader", "POST": "writer", "PUT": "writer", "PATCH": "writer", "DELETE": "admin"}
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
LOCAL_HOSTS = ("127.0.0.1", "::1", "localhost")


def role(name: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """`openapi_extra` declaring the role a route needs (merged into `extra`)."""
    assert name == PUBLIC or name in ROLES, name
    return {**(extra or {}), ROLE_KEY: name}


def reads(extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """`openapi_extra` of a POST that only reads (queries): readers may call it."""
    return role("reader", extra)


def api_routes(app: FastAPI) -> list[Any]:
    """Every API route with its effective (prefixed) path, included routers resolved; each has
    `path_format`, `methods`, `openapi_extra` and `endpoint` like an `APIRoute`."""
    return [rc for rc in routing.iter_route_contexts(app.routes) if isinstance(rc.original_route, APIRoute)]


def role_of(route: APIRoute) -> str:
    """The role a route needs: declared, else implied by its method (the strictest one)."""
    declared = (route.openapi_extra or {}).get(ROLE_KEY)
    if declared:
        return declared
    implied = [BY_METHOD.get(m, "admin") for m in route.methods or ("GET",)]
    return max(implied, key=ROLES.index)


def declared_media(route: APIRoute) -> tuple[str, ...] | None:
    """The body media types a route declares (None: it declares no body)."""
    body = (route.openapi_extra or {}).get("requestBody") or {}
    content = body.get("content")
    if content:
        return tuple(m.lower() for m in content)
    if route.body_field is not None:  # a body FastAPI reads itself (a pydantic parameter)
        return ("application/json",)
    return None


@dataclass(frozen=True)
class Caller:
    """The one making a request: a token, or (authentication off) the local client."""

    token: Token | None
    key: str

    @property
    def open(self) -> bool:
        return self.token is None

    def grant(self) -> Grant | None:
        """What the store view lets this caller do (None: everything: authentication is off)."""
        if self.token is None:
            return None
        t = self.token
        return Grant(t.group, t.memories, write=t.allows("writer"), admin=t.allows("admin"))

    def access(self, visibility: str | None) -> Access | None:
        """Who may read a memory this caller writes with `?visibility=` (None: keep / default)."""
        if visibility is None:
            return None
        return Access(None if self.token is None else self.token.group, public=visibility == "public")


def token_table(request: Request) -> TokenTable:
    app = request.app
    return app_state(app, "token_table", lambda: TokenTable(app.state.store))


def limiter(request: Request) -> RateLimiter:
    app = request.app
    return app_state(app, "rate_limiter", lambda: RateLimiter(app.state.settings.rate_limit))


def _bearer(request: Request) -> str | None:
    header = request.headers.get("authorization")
    if not header:
        return None
    scheme, _, value = header.partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else ""


def unauthorized(detail: str) -> Problem:
    return Problem.at(
        401,
        "Unauthorized",
        "/header/authorization",
        detail,
        summary=detail,
        headers={"WWW-Authenticate": 'Bearer realm="robomemory"'},
    )


def forbidden(detail: str, pointer: str = "/header/authorization") -> Problem:
    return Problem.at(403, "Forbidden", pointer, detail, summary=detail)


def _own_origin(request: Request) -> str:
    host = request.headers.get("host", "")
    return f"{request.url.scheme}://{host}".lower()


def check_origin(request: Request) -> None:
    if request.method in SAFE_METHODS:  # before the headers: most requests are reads
        return
    origin = request.headers.get("origin")
    if origin is None:
        return
    allowed = {o.lower().rstrip("/") for o in request.app.state.settings.cors_origins}
    if origin.lower().rstrip("/") not in allowed | {_own_origin(request)}:
        raise forbidden(f"requests from pages of {origin} are not accepted (ROBOMEMORY_CORS_ORIGINS)", "/header/origin")


def check_media(request: Request, media: tuple[str, ...] | None) -> None:
    """A body must come with a content type the route declares (`media`: `declared_media`)."""
    if request.method in SAFE_METHODS:
        return
    has_body = request.headers.get("content-length", "0") != "0" or "transfer-encoding" in request.headers
    if media is None or not has_body:
        return
    given = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if given not in media:  # none at all was refused already (`service.body`), before reading
        detail = f"content type {given or '(none)'!r} is not accepted here; send one of {', '.join(media)}"
        raise Problem.at(415, "Unsupported media type", "/header/content-type", detail, summary=detail)


def host_name(value: str) -> str | None:
    """The host of a `Host` header value (port dropped, brackets of an IPv6 literal dropped,
    lower case, a trailing dot dropped); None when it is not one host and an optional port."""
    value = value.strip().lower()
    if value.startswith("["):
        inside, bracket, rest = value[1:].partition("]")
        if not bracket or (rest and not (rest.startswith(":") and rest[1:].isdigit())):
            return None
        return inside or None
    name, colon, port = value.rpartition(":") if ":" in value else (value, "", "")
    if colon and not port.isdigit():
        return None
    name = name.removesuffix(".")
    if not name or any(c in name for c in "@/\\ :[]?#%"):
        return None
    return name


def loopback_name(host: str) -> bool:
    """`localhost`, or an address literal of the loopback network (127.0.0.0/8 written as a dotted
    quad, ::1, ::ffff:127.x.x.x): names no DNS answer can point elsewhere."""
    if host == "localhost":
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    mapped = getattr(address, "ipv4_mapped", None)
    return bool(address.is_loopback or (mapped is not None and mapped.is_loopback))


def check_host(request: Request) -> None:
    """With authentication off, the request must name this machine (see the module docstring):
    exactly one `Host`, a loopback name or one of `ROBOMEMORY_ALLOWED_HOSTS`. In-process test
    transports (a client that is no IP address) have no network peer to rebind and pass; a
    client name a proxy header set (uvicorn trusts `X-Forwarded-For` from 127.0.0.1, which a
    rebinding page is) never does."""
    headers = request.scope.get("headers") or ()
    address = request.scope.get("client")
    forwarded = any(k in (b"x-forwarded-for", b"forwarded") for k, _ in headers)
    if address and not _is_ip(address[0]) and not forwarded:
        return
    given = [v.decode("latin-1") for k, v in headers if k == b"host"]
    host = host_name(given[0]) if len(given) == 1 else None
    allowed = {h.strip().lower().removesuffix(".") for h in request.app.state.settings.allowed_hosts}
    if host is not None and (loopback_name(host) or host in allowed):
        return
    shown = ", ".join(repr(g) for g in given) or "none"
    detail = (
        f"authentication is off, so only requests to this machine's own names are served, not Host {shown} "
        "(a page of another site can reach a local server through a name of its own); "
        "add the name to ROBOMEMORY_ALLOWED_HOSTS or create a token"
    )
    raise Problem.at(421, "Misdirected request", "/header/host", detail, summary=detail)


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


def _remote_host(host: str) -> bool:
    """A non-loopback IP address (test clients and sockets have no IP: not remote)."""
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@lru_cache(maxsize=4096)
def open_caller(client: str | None) -> Caller:
    """The caller at a client address (None: a test client or socket without one) while
    authentication is off; a 403 problem for a remote one. One per address, not per request."""
    if client is not None and _remote_host(client):
        raise forbidden(
            "authentication is off (the store holds no token), so only local clients are "
            "served; create a token with `robomemory token create`"
        )
    return Caller(None, f"client:{client or 'local'}")


def identify(request: Request, needed: str) -> Caller:
    """The caller, or a 401/403 problem (see the module docstring)."""
    table = token_table(request)
    tokens = table.current()
    address = request.scope.get("client")
    client = address[0] if address else None
    if not tokens:
        caller = open_caller(client)  # a remote client first: it is refused whatever it names
        check_host(request)
        return caller
    bearer = _bearer(request)
    if needed == PUBLIC:  # public whatever the header holds: a valid token is still its caller
        token = table.lookup(bearer, tokens) if bearer else None
        return Caller(token, f"token:{token.id}") if token else Caller(None, f"client:{client or 'local'}")
    if bearer is None:
        raise unauthorized("this server needs a bearer token: send `Authorization: Bearer <token>`")
    token = table.lookup(bearer, tokens)
    if token is None:
        raise unauthorized("the bearer token is not valid (unknown, malformed or revoked)")
    if needed != PUBLIC and not token.allows(needed):
        raise forbidden(f"this needs the {needed} role; the token is a {token.role}")
    return Caller(token, f"token:{token.id}")


def check_rate(request: Request, caller: Caller) -> None:
    rl = limiter(request)
    wait = rl.retry_after(caller.key)
    if wait > 0:
        per_minute = request.app.state.settings.rate_limit
        detail = f"more than {per_minute} requests a minute (ROBOMEMORY_RATE_LIMIT); retry in {rl.header(wait)} s"
        raise Problem.at(429, "Too many requests", "", detail, summary=detail, headers={"Retry-After": rl.header(wait)})


def route_guard(route: Any) -> tuple[str, tuple[str, ...] | None]:
    """(the role a route needs, the body media types it declares), worked out once per route;
    anything but an API route (a mount, no route at all) is public and takes no body."""
    if not isinstance(route, APIRoute):
        return PUBLIC, None
    return per_route(route, "_guard", lambda r: (role_of(r), declared_media(r)))


async def authorize(request: Request) -> Caller:
    """The app-wide guard (see the module docstring); the caller is also `request.state.caller`."""
    needed, media = route_guard(request.scope.get("route"))
    check_origin(request)
    caller = identify(request, needed)
    check_media(request, media)
    check_rate(request, caller)
    request.state.caller = caller
    return caller


def caller_of(request: Request) -> Caller:
    """The request's caller (set by `authorize`; an unguarded test app: the open caller)."""
    return getattr(request.state, "caller", None) or Caller(None, "local")
