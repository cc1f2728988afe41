"""Shared route dependencies: the caller, the store as the caller may see it, settings, bodies."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool

from memories.store.base import MemoryNotFound, Store
from memories.store.scoped import ScopedStore
from memories.validation import loads
from service.auth import Caller, caller_of
from service.config import Settings
from service.problems import InvalidBody

BodyT = TypeVar("BodyT", bound=BaseModel)

#: bodies up to this many bytes are decoded in place: that takes microseconds, less than the hop
#: to a worker thread and back; larger ones are decoded there, so the event loop keeps serving
INLINE_JSON = 64 * 1024
#: each `json_body` dependency -> the model it validates (`service.openapi.document_bodies`)
BODY_MODELS: dict[Callable[..., Any], type[BaseModel]] = {}


# The dependencies are coroutines: FastAPI runs a plain function dependency on a worker thread,
# a hop to the thread pool and back per request for what is an attribute read.
async def get_caller(request: Request) -> Caller:
    return caller_of(request)


def store_for(request: Request) -> Store:
    """The store as the request's caller may see it (all of it while authentication is off)."""
    grant = caller_of(request).grant()
    store = request.app.state.store
    return store if grant is None else ScopedStore(store, grant)


async def get_store(request: Request) -> Store:
    return store_for(request)


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


CallerDep = Annotated[Caller, Depends(get_caller)]
StoreDep = Annotated[Store, Depends(get_store)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def require_memory(store: Store, memory_id: str) -> dict:
    """The memory's header, or a 404 problem."""
    head = store.header(memory_id)
    if head is None:
        raise MemoryNotFound(memory_id)
    return head


def json_body(model: type[BodyT], title: str = "Invalid request") -> Any:
    """A route parameter type: the JSON body validated as `model`.

    The body is decoded by `memories.validation.loads` (a 400 `Invalid JSON` / `Empty body`,
    the nesting-depth limit), a large one in a worker thread, then validated by pydantic; its errors go to
    the one `RequestValidationError` handler with `title`, pointing into the body itself.
    The spec documents the body as `model` (`service.openapi.document_bodies`).
    """

    async def dependency(request: Request) -> BodyT:
        body = await request.body()
        raw = loads(body) if len(body) <= INLINE_JSON else await run_in_threadpool(loads, body)
        try:
            return model.model_validate(raw)
        except ValidationError as exc:
            raise InvalidBody(({**e, "loc": ("body", *e["loc"])} for e in exc.errors()), title) from None

    BODY_MODELS[dependency] = model
    return Annotated[model, Depends(dependency)]
