"""Headless Debian Chromium driven by pip's playwright (never `playwright install`), and the
helpers the browser tests share: a live app under uvicorn, a watched page, matrix readers.

The live app (`live_app`) is the service on a fresh SQLite store, served by `serving`; each test
module subclasses `LiveApp` with what it loads.

The flags keep Chromium from reaching out to the network (this machine's network is closed,
and background connections would show up as failed requests) and let it run as root. On top of
that every watched page routes requests: anything not addressed to the loopback app is aborted
and recorded, and a test fails if a page even tried (the dashboards must work offline).
"""

from __future__ import annotations

import os
import re
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import urlsplit

import httpx
import pytest

from tests.processes import free_port

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ARTIFACTS = Path(__file__).parent / "artifacts"
DESKTOP = {"width": 1280, "height": 800}
PHONE = {"width": 390, "height": 844}
READY = "main[data-ready]"
LOCAL_HOSTS = {"127.0.0.1", "localhost", "[::1]", "::1"}


def require_chromium() -> None:
    """Skip the calling test module without Debian's Chromium; in CI (`make install` puts it there) fail."""
    if CHROMIUM.exists():
        return
    if os.environ.get("CI"):
        pytest.fail(f"{CHROMIUM} not installed, though `make install` should have installed it", pytrace=False)
    pytest.skip(f"{CHROMIUM} not installed (apt-get install chromium)", allow_module_level=True)


def launch(playwright: Any) -> Any:
    """A headless browser from the `sync_playwright()` context."""
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)


@contextmanager
def chromium() -> Iterator[Any]:
    """A launched headless browser (see `launch`), closed on exit."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = launch(p)
        try:
            yield b
        finally:
            b.close()


@contextmanager
def serving(app: Any) -> Iterator[str]:
    """`app` under uvicorn on a free loopback port, in a thread; yields the base URL."""
    import uvicorn

    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, name=f"uvicorn-{port}", daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 20
        while not server.started:
            if not thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.05)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(15)


@dataclass
class LiveApp:
    """The app under uvicorn: its base URL and an HTTP client on it."""

    base: str
    http: httpx.Client

    def get(self, path: str) -> Any:
        r = self.http.get(path)
        r.raise_for_status()
        return r.json()

    def post_memory(self, doc: dict[str, Any]) -> str:
        """Store a v1 document over the API (must answer 201); its memory id."""
        r = self.http.post("/memories", json=doc)
        assert r.status_code == 201, r.text
        return r.json()["id"]


L = TypeVar("L", bound=LiveApp)


@contextmanager
def live_app(store_dir: Path, make: Callable[[str, httpx.Client], L]) -> Iterator[L]:
    """The service on a fresh SQLite store in `store_dir`, served (`serving`); yields `make(base, client)`."""
    from memories.store.sqlite import SQLiteStore
    from service.app import create_app
    from service.config import Settings

    store = SQLiteStore(store_dir)
    try:
        with serving(create_app(Settings(), store)) as base, httpx.Client(base_url=base, timeout=60) as http:
            yield make(base, http)
    finally:
        store.close()


def live_fixture(store_name: str, make: Callable[[str, httpx.Client], L], load: Callable[[L], None]) -> Any:
    """A module-scoped `live` fixture: `live_app` on a temp store named `store_name`, filled by `load`."""

    @pytest.fixture(scope="module")
    def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[L]:
        with live_app(tmp_path_factory.mktemp(store_name), make) as state:
            load(state)
            yield state

    return live


def is_local(url: str) -> bool:
    """Loopback http(s) and the browser's own schemes (data:, blob:, about:) count as local."""
    parts = urlsplit(url)
    if parts.scheme in ("data", "blob", "about"):
        return True
    return parts.hostname in LOCAL_HOSTS or f"[{parts.hostname}]" in LOCAL_HOSTS


# ----------------------------------------------------------------------------- a watched page
@dataclass
class Watch:
    """Everything that went wrong while a page was open, except the responses it expects."""

    allowed: tuple[tuple[str, int], ...]  # (url regex, status)
    problems: list[str] = field(default_factory=list)
    outside: list[str] = field(default_factory=list)  # non-local requests attempted (and aborted)

    def expected(self, url: str, status: int | None = None) -> bool:
        return any(re.search(rx, url) and (status is None or status == code) for rx, code in self.allowed)

    def on_console(self, msg: Any) -> None:
        if msg.type != "error":
            return
        url = (msg.location or {}).get("url", "")
        if msg.text.startswith("Failed to load resource") and self.expected(url):
            return
        self.problems.append(f"console error: {msg.text} ({url})")

    def on_response(self, response: Any) -> None:
        if response.status >= 400 and not self.expected(response.url, response.status):
            self.problems.append(f"HTTP {response.status} {response.request.method} {response.url}")

    def on_failed(self, request: Any) -> None:
        if not is_local(request.url):
            return  # aborted by the offline route; recorded in `outside`
        self.problems.append(f"request failed: {request.url} {request.failure}")

    def block(self, route: Any) -> None:
        self.outside.append(route.request.url)
        route.abort("internetdisconnected")


@contextmanager
def opened(browser: Any, url: str, viewport: dict[str, int] = DESKTOP, allowed=()) -> Iterator[tuple[Any, Watch]]:
    """A fresh offline page at `url`, ready; on exit, fail on anything the watch collected."""
    context = browser.new_context(viewport=viewport)
    watch = Watch(tuple(allowed))
    context.route(lambda u: not is_local(u), watch.block)
    page = context.new_page()
    page.set_default_timeout(20_000)
    page.on("console", watch.on_console)
    page.on("pageerror", lambda exc: watch.problems.append(f"page error: {exc}"))
    page.on("requestfailed", watch.on_failed)
    page.on("response", watch.on_response)
    try:
        page.goto(url, timeout=60_000)  # a loaded machine (parallel suites) can take long for the first page
        page.wait_for_selector(READY, state="attached")
        yield page, watch
        settle(page)
        assert watch.outside == [], f"the page tried to reach the internet: {watch.outside}"
        assert watch.problems == [], watch.problems
    finally:
        context.close()


def settle(page: Any) -> None:
    """Wait until the page is ready and the network quiet (bounded: a stuck idle is no failure)."""
    page.wait_for_selector(READY, state="attached")
    try:
        page.wait_for_load_state("networkidle", timeout=5_000)
    except Exception:  # noqa: BLE001 - Playwright's TimeoutError; pending requests show up as problems
        pass


def shot(page: Any, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path


def overflow(page: Any) -> int:
    """How many px the document is wider than the viewport (0 = no horizontal scrolling)."""
    return int(page.evaluate("document.documentElement.scrollWidth - window.innerWidth"))


# ----------------------------------------------------------------------------- matrices
def rendered_matrix(page: Any) -> dict[str, dict[str, int]]:
    """{row label: {col label: count}} as the page shows it (non-zero cells)."""
    cells = page.eval_on_selector_all(
        "#matrix tbody button.cell[data-col]:not([data-col=''])",
        "bs => bs.map(b => [b.dataset.row, b.dataset.col, Number(b.dataset.count), b.textContent])",
    )
    out: dict[str, dict[str, int]] = {}
    for row, col, count, text in cells:
        if count:
            assert text.replace(",", "") == str(count)
            out.setdefault(row, {})[col] = count
    return out


def api_matrix(m: dict[str, Any]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for i, row in enumerate(m["rows"]):
        for j, col in enumerate(m["cols"]):
            if m["counts"][i][j]:
                out.setdefault(row, {})[col] = m["counts"][i][j]
    return out


def column_totals(page: Any) -> dict[str, int]:
    return dict(
        page.eval_on_selector_all(
            "#matrix tfoot td[data-col-total]",
            "ts => ts.map(t => [t.dataset.colTotal, Number(t.innerText.replace(/[,\\s]/g, ''))])",
        )
    )


def row_labels(page: Any) -> list[str]:
    return page.eval_on_selector_all("#matrix tbody tr", "rs => rs.map(r => r.dataset.row)")


def check_rarest_column_cell(page: Any, expected: Counter[str]) -> None:
    """On the error matrix: rows sorted by the rarest failure column start with that column's
    largest cell, and clicking the cell lists as many failures."""
    rarest = min(expected, key=lambda k: (expected[k], k))
    page.locator(f"#matrix thead button.hdr[data-label='{rarest}']").click()
    first = row_labels(page)[0]
    cells = rendered_matrix(page)
    assert cells[first][rarest] == max(r.get(rarest, 0) for r in cells.values())
    page.locator(f"#matrix button.cell[data-row='{first}'][data-col='{rarest}']").click()
    page.wait_for_selector("#cell-table tbody tr")
    assert page.locator("#cell-table tbody tr").count() == cells[first][rarest]


def owl_failure_counts(source: Path | Any) -> Counter[str]:
    """Failures per type straight from the OWL (a path or an rdflib graph): objects of
    knowrob:eventFailure, typed by their one KnowRob class."""
    import rdflib

    g = source
    if not isinstance(source, rdflib.Graph):
        g = rdflib.Graph()
        g.parse(source, format="xml")
    knowrob = rdflib.Namespace("http://knowrob.org/kb/knowrob.owl#")
    counts: Counter[str] = Counter()
    for failure in set(g.objects(None, knowrob.eventFailure)):
        types = [t for t in g.objects(failure, rdflib.RDF.type) if str(t).startswith(str(knowrob))]
        assert len(types) == 1, (failure, types)
        counts[str(types[0]).removeprefix(str(knowrob))] += 1
    return counts


# ----------------------------------------------------------------------------- the action tree
TREE_ROWS_JS = """
async () => {
  const box = document.getElementById("tree");
  const list = box.querySelector("ul[role=tree]");
  const total = Number(list.dataset.rows);
  const seen = new Map();
  const frame = () => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
  box.scrollTop = 0;
  await frame();
  for (;;) {
    let last = -1;
    for (const li of list.querySelectorAll("li[data-row]")) {
      const row = Number(li.dataset.row);
      seen.set(row, [li.dataset.id, li.dataset.status, Number(li.dataset.depth), li.innerText]);
      last = Math.max(last, row);
    }
    if (last >= total - 1 || last < 0) break;
    box.scrollTop = last * (list.scrollHeight / total);
    await frame();
  }
  box.scrollTop = 0;
  return [total, [...seen.entries()].sort((a, b) => a[0] - b[0]).map(([, r]) => r)];
}
"""


@dataclass
class TreeRow:
    id: str
    status: str
    depth: int
    text: str


def tree_rows(page: Any) -> list[TreeRow]:
    """Every row of the (virtualised) action tree in display order, read by scrolling its box
    from top to bottom; asserts each row was seen once and the tree's own count agrees."""
    total, rows = page.evaluate(TREE_ROWS_JS)
    assert len(rows) == total, (len(rows), total)
    return [TreeRow(*r) for r in rows]


def tree_in_view(page: Any) -> dict[str, str]:
    """{action id: row text} of the tree rows inside the tree box's visible band now (no scrolling)."""
    return dict(
        page.eval_on_selector(
            "#tree",
            """box => { const b = box.getBoundingClientRect();
                return [...box.querySelectorAll("li[data-id]")].filter((li) => {
                  const r = li.getBoundingClientRect(); return r.bottom > b.top && r.top < b.bottom;
                }).map((li) => [li.dataset.id, li.innerText]); }""",
        )
    )


def tree_dom_rows(page: Any) -> int:
    """How many rows of the tree exist in the DOM now (a window, for a big tree)."""
    return page.locator("#tree li[data-id]").count()


# ----------------------------------------------------------------------------- upload
def drop_file(page: Any, name: str, text: str, mime: str = "application/json") -> None:
    """Drag-and-drop one file onto the memories page's drop zone."""
    page.evaluate(
        """([name, text, mime]) => {
            const dt = new DataTransfer();
            dt.items.add(new File([text], name, { type: mime }));
            const drop = document.getElementById("drop");
            for (const type of ["dragover", "drop"]) {
                drop.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true }));
            }
        }""",
        [name, text, mime],
    )


# ----------------------------------------------------------------------------- accessibility
CONTRAST_JS = """
([selector, limit]) => {
  const lum = (c) => {
    const [r, g, b] = c.map((v) => { v /= 255; return v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; });
    return 0.2126 * r + 0.7152 * g + 0.0722 * b;
  };
  const rgba = (s) => (s.match(/[\\d.]+/g) || []).map(Number);
  const over = (top, under) => {
    const a = top.length > 3 ? top[3] : 1;
    return [0, 1, 2].map((i) => top[i] * a + under[i] * (1 - a));
  };
  const background = (node) => {
    const stack = [];
    for (let n = node; n && n.nodeType === 1; n = n.parentElement) {
      stack.push(rgba(getComputedStyle(n).backgroundColor));
    }
    let bg = [255, 255, 255];
    for (const c of stack.reverse()) if (c.length > 3 ? c[3] > 0 : c.length === 3) bg = over(c, bg);
    return bg;
  };
  const shown = [];
  for (const n of document.querySelectorAll(selector)) {  // checkVisibility: closed <details> content is hidden
    if (shown.length >= limit) break;
    const visible = n.checkVisibility({ contentVisibilityAuto: true, visibilityProperty: true });
    if (visible && n.textContent.trim()) shown.push(n);
  }
  return shown.map((n) => {
    const fg = over(rgba(getComputedStyle(n).color), background(n));
    const [a, b] = [lum(fg), lum(background(n))].sort((x, y) => y - x);
    return [n.textContent.trim().slice(0, 40), Math.round(((a + 0.05) / (b + 0.05)) * 100) / 100];
  });
}
"""


def contrasts(page: Any, selector: str, limit: int = 400) -> list[tuple[str, float]]:
    """(text, WCAG contrast ratio against the composited background) of the first `limit` visible matches."""
    return [tuple(x) for x in page.evaluate(CONTRAST_JS, [selector, limit])]
