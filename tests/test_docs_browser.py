"""/docs and /redoc in a real browser with the network blocked: the operations are listed."""

from __future__ import annotations

import pytest

from tests.browser import LiveApp as Live
from tests.browser import Watch, is_local, live_app, require_chromium

pytestmark = pytest.mark.browser
require_chromium()


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with live_app(tmp_path_factory.mktemp("docs"), Live) as app:
        yield app


@pytest.mark.parametrize(("path", "operation"), [("/docs", ".opblock"), ("/redoc", "[data-section-id^='tag/']")])
def test_api_docs_render_offline(browser, live, path, operation):
    context = browser.new_context()
    watch = Watch(())
    context.route(lambda u: not is_local(u), watch.block)
    page = context.new_page()
    page.on("pageerror", lambda exc: watch.problems.append(f"page error: {exc}"))
    try:
        page.goto(live.base + path)
        page.wait_for_selector(operation, timeout=30_000)
        text = page.inner_text("body")
        assert "/memories/import" in text or "Import a ROS bag" in text
        # ReDoc's "powered by" logo is inlined (service.docs_offline): nothing leaves the machine
        assert watch.outside == [], f"the docs tried to reach the internet: {watch.outside}"
        assert watch.problems == []
    finally:
        context.close()


def test_the_redoc_bundle_is_served_without_its_cdn_logo(live):
    import urllib.request

    with urllib.request.urlopen(live.base + "/static-offline-docs/redoc.standalone.js") as r:
        body = r.read()
    assert b"cdn.redoc.ly" not in body and b"data:image/svg+xml" in body and len(body) > 100_000
