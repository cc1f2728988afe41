"""KnowRob OWL helpers the importer tests share: the shared logs, local names, tiny hand-written logs."""

from __future__ import annotations

from pathlib import Path

import pytest
import rdflib

LOGS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "knowrob_data" / "logs"
KR = rdflib.Namespace("http://knowrob.org/kb/knowrob.owl#")
LOG = "http://x/log#"


def need(path: Path) -> Path:
    """`path`, or skip the test when the shared data is not beside the repository."""
    if not path.exists():
        pytest.skip(f"shared data not found at {path}")
    return path


def ln(node) -> str:
    """The local name of an IRI (after the last `#`)."""
    return str(node).rsplit("#", 1)[-1]


def owl_log(individuals: dict[str, dict[str, str]], element: str = "rdf:Description") -> bytes:
    """A tiny KnowRob log in RDF/XML, one `element` per individual of the log namespace `LOG`.

    `individuals` maps a name to its properties: `type` is its KnowRob class, `label` an
    rdfs:label, every other key a knowrob property pointing at the log individual it names.
    """
    lines = [
        '<?xml version="1.0"?>',
        '<rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#"',
        f'  xmlns:owl="http://www.w3.org/2002/07/owl#" xmlns:knowrob="{KR}"',
        '  xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#">',
    ]
    for name, properties in individuals.items():
        lines.append(f' <{element} rdf:about="{LOG}{name}">')
        for key, value in properties.items():
            if key == "type":
                lines.append(f'  <rdf:type rdf:resource="{KR}{value}"/>')
            elif key == "label":
                lines.append(f"  <rdfs:label>{value}</rdfs:label>")
            else:
                lines.append(f'  <knowrob:{key} rdf:resource="{LOG}{value}"/>')
        lines.append(f" </{element}>")
    lines.append("</rdf:RDF>")
    return "\n".join(lines).encode()
