"""`encodings.Json`: the answer orjson encodes, with exactly the headers Starlette would give it."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
from starlette.responses import Response

from service.encodings import JSON, Json


@pytest.mark.parametrize(
    ("content", "kwargs"),
    [
        ({"frame": "f04", "position": [0.5, 1.0, 2.0]}, {}),
        (b'{"already":"encoded"}', {}),
        ({"a": 1}, {"status_code": 201}),
        ({"a": 1}, {"headers": {"Location": "/memories/a"}}),
        ({"a": 1}, {"status_code": 204}),
        ({"a": 1}, {"media_type": "application/problem+json"}),
    ],
)
def test_headers_are_starlettes(content: object, kwargs: dict) -> None:
    answer = Json(content, **kwargs)
    plain = Response(answer.body, **{"media_type": JSON, **kwargs})
    assert answer.raw_headers == plain.raw_headers


def test_numpy_arrays_are_encoded() -> None:
    answer = Json({"t": np.array([1.5, 2.5])})
    assert orjson.loads(answer.body) == {"t": [1.5, 2.5]}
