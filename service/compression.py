"""gzip for the few big answers a page waits for: Plotly's bundle and a memory's timeline.

Small answers go out as they are (compressing costs more than it saves on them, and the
service's hot routes stay without a compressing middleware); a body of at least `MIN_SIZE`
bytes is gzipped when the client accepts it (`Accept-Encoding`), with `Vary: Accept-Encoding`
either way. The static files under /ui/static have Starlette's `GZipMiddleware` (service.routes.ui).
"""

from __future__ import annotations

import gzip

from starlette.requests import Request
from starlette.responses import Response

#: bodies smaller than this go out uncompressed
MIN_SIZE = 64 * 1024
#: zlib's level: 5-6 compress JSON and JavaScript about as well as 9 at a third of the CPU
LEVEL = 5


def accepts_gzip(request: Request) -> bool:
    """Whether `Accept-Encoding` allows gzip (named, or `*`, with a non-zero q)."""
    for part in request.headers.get("accept-encoding", "").split(","):
        coding, _, params = part.strip().partition(";")
        q = params.replace(" ", "").removeprefix("q=") if params.strip().startswith("q") else "1"
        if coding.strip().lower() in ("gzip", "*") and _weight(q) > 0:
            return True
    return False


def _weight(q: str) -> float:
    try:
        return float(q)
    except ValueError:
        return 0.0


def compress(body: bytes) -> bytes:
    return gzip.compress(body, compresslevel=LEVEL, mtime=0)


def gzipped(request: Request, body: bytes, media_type: str, headers: dict[str, str] | None = None) -> Response:
    """`body` as a response, gzipped when it is big and the client accepts gzip."""
    out = {**(headers or {}), "Vary": "Accept-Encoding"}
    if len(body) >= MIN_SIZE and accepts_gzip(request):
        return Response(compress(body), media_type=media_type, headers={**out, "Content-Encoding": "gzip"})
    return Response(body, media_type=media_type, headers=out)
