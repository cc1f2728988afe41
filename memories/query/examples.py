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


def question_number(example: dict[str, Any]) -> int:
    """The number of the user question (questions-users-ask.md) an example answers."""
    return int(example["question"].split(".", 1)[0])


def anchor(title: str) -> str:
    """GitHub's heading anchor for a title."""
    kept = "".join(c for c in title.lower() if c.isalnum() or c in " -_")
    return kept.replace(" ", "-")


def coverage(examples: list[dict[str, Any]]) -> str:
    """A table: each question number with links to the examples answering it."""
    by_q: dict[int, list[dict[str, Any]]] = {}
    for e in examples:
        by_q.setdefault(question_number(e), []).append(e)
    rows = ["| question | answered by |", "|---|---|"]
    for q in sorted(by_q):
        links = ", ".join(f"[{e['title']}](#{anchor(e['title'])})" for e in by_q[q])
        rows.append(f"| {q} | {links} |")
    return "\n".join(rows)


def render(examples: list[dict[str, Any]] | None = None) -> str:
    """The generated section, markers included."""
    examples = examples if examples is not None else load()
    body = "\n".join(render_one(e) for e in examples)
    return f"{BEGIN}\n\n{coverage(examples)}\n\n{body}\n{END}"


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
