"""Shared route dependencies."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from memories.store.base import MemoryNotFound, Store
from service.config import Settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


StoreDep = Annotated[Store, Depends(get_store)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def require_memory(store: Store, memory_id: str) -> dict:
    """The memory's header, or a 404 problem."""
    head = store.header(memory_id)
    if head is None:
        raise MemoryNotFound(memory_id)
    return head
