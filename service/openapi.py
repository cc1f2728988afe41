"""OpenAPI descriptions of JSON bodies that routes read themselves.

Routes that parse their own body (so that problem pointers name the body's fields, not
`/body/...`) still document it: `documented(Model)` is their `openapi_extra`.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        ref = node.get("$ref", "")
        if ref.startswith("#/$defs/"):
            return _inline(defs[ref.removeprefix("#/$defs/")], defs)
        return {k: _inline(v, defs) for k, v in node.items() if k != "$defs"}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def documented(cls: type[BaseModel]) -> dict[str, Any]:
    """`openapi_extra` describing a JSON body the route reads itself (for its own pointers)."""
    schema = cls.model_json_schema()
    body = _inline(schema, schema.get("$defs", {}))
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": body}}}}
