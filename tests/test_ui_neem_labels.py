"""The memory view in a real browser: a NEEM's annotation triples are shown as labels and comments
where their entities are shown (the selected action, its type, its participants), and they are
no annotations of the episode (no annotation lane, no "Annotations vs derived" panel)."""

from __future__ import annotations

from typing import Any

import pytest

from tests.browser import LiveApp, live_fixture, opened, require_chromium
from tests.test_import_neem_annotations import neem, ontology_notes

pytestmark = pytest.mark.browser
import playwright.sync_api  # noqa: E402,F401 - a dev dependency: missing means a broken install

require_chromium()


def load(live: LiveApp) -> None:
    files = [(name, (name, data)) for name, data in neem(ontology_notes(n_filler=200)).items()]
    r = live.http.post("/memories/import", files=files)
    assert r.status_code == 201, r.text
    live.neem = r.json()["id"]  # type: ignore[attr-defined]


live = live_fixture("neem-labels-store", LiveApp, load)


def test_labels_on_the_selected_action_and_no_annotation_panel(live: LiveApp, browser: Any):
    memory = live.neem  # type: ignore[attr-defined]
    with opened(browser, f"{live.base}/ui/memories/{memory}#action-Act_1") as (page, _):
        page.wait_for_selector("#gantt .main-svg")
        page.wait_for_selector("#selected table[data-action='Act_1']")
        text = page.locator("#selected").inner_text()
        assert "first pick-up of the day" in text  # the action's comment
        assert "Cup_1 (the blue cup)" in text  # its participant's label
        assert not page.locator("#agreement-section").is_visible()
        lanes = page.evaluate("() => document.getElementById('gantt').layout.yaxis.categoryarray")
        assert not any(n.startswith(("annotation", "Ann ")) for n in lanes)
