"""The example queries: one data file (`examples.json`) feeds `GET /query/examples`, the tests and
the examples section of `memories/QUERY.md`, so the three cannot drift apart.

`python -m memories.query.examples` rewrites that section of QUERY.md from the data file; a test
checks that the committed QUERY.md equals the rendering.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

DATA = Path(__file__).resolve().parent / "examples.json"
QUERY_MD = Path(__file__).resolve().parents[1] / "QUERY.md"
BEGIN = "<!-- examples:begin (generated from memories/query/examples.json; edit that file) -->"
END = "<!-- examples:end -->"
FENCE = {"json": "json", "sparql": "sparql"}


@cache
def _raw() -> str:
    return DATA.read_text(encoding="utf-8")


def load() -> list[dict[str, Any]]:
    """Every example: `title`, `question`, `language` (json|sparql), `query`, optional `knowrob`, `note`."""
    return json.loads(_raw())


def query_text(example: dict[str, Any]) -> str:
    """The query as shown in QUERY.md: JSON bodies pretty-printed, SPARQL as its text."""
    if example["language"] == "sparql":
        return example["query"]["query"].strip()
    return json.dumps(example["query"], indent=2, ensure_ascii=False)


def render_one(example: dict[str, Any]) -> str:
    lines = [f"### {example['title']}", "", f"*{example['question']}*", ""]
    if example["language"] == "sparql":
        lines += [f"`POST /sparql` on memory `{example['query']['memory']}`:", ""]
    else:
        lines += ["`POST /query`:", ""]
    lines += [f"```{FENCE[example['language']]}", query_text(example), "```", ""]
    if example.get("note"):
        lines += [example["note"], ""]
    if example.get("knowrob"):
        lines += ["KnowRob:", "", "```prolog", example["knowrob"], "```", ""]
    return "\n".join(lines)


def render(examples: list[dict[str, Any]] | None = None) -> str:
    """The generated section, markers included."""
    body = "\n".join(render_one(e) for e in (examples if examples is not None else load()))
    return f"{BEGIN}\n\n{body}\n{END}"


def splice(markdown: str, section: str) -> str:
    """`markdown` with the text between the markers replaced by `section`."""
    head, _, rest = markdown.partition(BEGIN)
    _, _, tail = rest.partition(END)
    return head + section + tail


def section_of(markdown: str) -> str:
    _, _, rest = markdown.partition(BEGIN)
    inner, _, _ = rest.partition(END)
    return BEGIN + inner + END


def main() -> None:
    QUERY_MD.write_text(splice(QUERY_MD.read_text(encoding="utf-8"), render()), encoding="utf-8")


if __name__ == "__main__":
    main()
