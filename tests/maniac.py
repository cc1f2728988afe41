"""MANIAC key-frame graphs (`../shared/data/maniac/training/`) as v1 documents, for the relation
and affordance benches and tests: read by the one MANIAC reader, the importer
(`memories.importers.maniac_graphml`), exactly as `POST /memories/import` reads an upload.

`null` segments: the importer keeps each as an object of type `Unknown` (the table top, the
background, unlabelled items), because they can be the support an object leaves or joins
(ESEC needs those contacts) and nothing says two of them are one thing. An earlier reader here
left them out; the benches now measure what the service does with a real upload: `Unknown`
objects take part in the relations and in the affordance CRF as nodes, but have no expected
class, so they are never scored. Segments of one label that stay together are merged into one
object (`parts`), and samples without depth are handled as the importer documents.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from memories.importers.maniac_graphml import import_maniac

ROOT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "maniac" / "training"


def demo_dirs(root: Path = ROOT) -> list[Path]:
    """The demonstration folders (`<ACTION>_SECs/<demo>/`, each with one `GraphML.xml`)."""
    return sorted(p.parent for p in root.glob("*_SECs/*/GraphML.xml"))


def demo_id(path: Path) -> str:
    return f"maniac-{path.name.lower()}"


def memory_doc(path: Path) -> dict[str, Any]:
    """One demonstration folder (or its `GraphML.xml`) as the importer's v1 document, with the
    memory id `maniac-<demo>`."""
    graph = path / "GraphML.xml" if path.is_dir() else path
    doc = import_maniac(graph.read_bytes(), "/".join(graph.parts[-3:]))
    doc["memory"]["id"] = demo_id(graph.parent)
    return doc
