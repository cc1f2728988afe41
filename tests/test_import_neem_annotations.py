"""A KnowRob 2 NEEM's `annotations` collection holds the ontology's annotation triples
(`rdfs:label`, `rdfs:comment`, `SOMA:symbol` of classes, properties and individuals): they import as
labels and comments of the entities they name, shown where those are shown, and never as
episodic annotations. Documents with a time of their own stay episodic annotations."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from memories.importers.knowrob_mongodump import import_files
from memories.store.sqlite import SQLiteStore
from memories.validation import parse_memory
from service.app import create_app
from service.config import Settings
from tests.test_import_mongodump import DUL, NEEM_NS, SOMA, dump, tf, triples, unix

RDFS = "http://www.w3.org/2000/01/rdf-schema#"
OWL = "http://www.w3.org/2002/07/owl#"


def note(s: str, p: str, v: str) -> dict:
    """One document of KnowRob's `annotations` collection (mng_annotations: `{s, p, v}`)."""
    return {"s": s, "p": p, "v": v}


def ontology_notes(n_filler: int = 0) -> list[dict]:
    """What a NEEM dump's annotations collection holds: mostly the ontologies' own annotations."""
    notes = [
        note("http://www.ontologydesignpatterns.org/ont/dul/DUL.owl", OWL + "versionInfo", "3.32"),
        note(RDFS + "Resource", RDFS + "comment", "The class resource, everything."),
        note(SOMA + "Cup", RDFS + "label", "cup"),
        note(SOMA + "Cup", RDFS + "comment", "A container for drinking."),
        note(SOMA + "PickingUp", RDFS + "comment", "A task in which an Agent lifts a piece of an object."),
        note(SOMA + "PickingUp", SOMA + "symbol", "pick-up"),
        note(DUL + "hasParticipant", RDFS + "comment", "A relation between an object and a process."),
        note(NEEM_NS + "Cup_1", RDFS + "label", "the blue cup"),
        note(NEEM_NS + "Cup_1", RDFS + "label", "Tasse"),  # a second label: kept, not lost
        note(NEEM_NS + "Act_1", RDFS + "comment", {"value": "first pick-up of the day"}),  # type: ignore[arg-type]
    ]
    notes += [note(f"{SOMA}Filler{i}", RDFS + "comment", f"filler class {i}") for i in range(n_filler)]
    return notes


def neem(notes: list[dict]) -> dict[str, bytes]:
    return {
        "roslog/tf.bson": dump([tf("cup", "map", 0.0), tf("cup", "map", 2.0)]),
        "roslog/triples.bson": dump(triples()),
        "roslog/annotations.bson": dump(notes),
    }


def test_annotation_triples_are_labels_of_entities_not_episodic_annotations():
    doc, arrays = import_files(neem(ontology_notes(n_filler=3137)))  # 3,147 documents, as in a real dump
    assert doc["annotations"] == []
    (cup,) = doc["objects"]
    assert (cup["label"], cup["other_labels"]) == ("the blue cup", {"label": ["Tasse"]})
    acts = {a["id"]: a for a in doc["actions"]}
    assert acts["Act_1"]["comment"] == "first pick-up of the day" and "label" not in acts["Act_2"]
    types = doc["memory"]["meta"]["type_labels"]
    assert types["Cup"] == {"label": "cup", "comment": "A container for drinking."}
    assert types["PickingUp"] == {
        "comment": "A task in which an Agent lifts a piece of an object.",
        "symbol": "pick-up",
    }
    assert doc["memory"]["meta"]["entity_annotations"] == {
        "documents": 3147,
        "episodic": 0,
        "unread": 0,
        "triples": 3147,
        "entities": 3144,
        "on_items": 2,
        "on_types": 2,
        "not_in_memory": 3140,  # DUL itself, rdfs:Resource, hasParticipant, the filler classes
    }
    memory = parse_memory(doc, arrays)
    assert memory.items("annotations") == [] and memory.objects_by_id()["Cup_1"]["label"] == "the blue cup"


def test_a_document_with_its_own_time_stays_an_episodic_annotation():
    timed = {"type": "Comment", "start": unix(0.6), "end": unix(0.9), "text": "wobbly", "objects": ["Cup_1"]}
    odd = {"remark": "no subject, no time"}
    doc, _ = import_files(neem([*ontology_notes(), timed, odd]))
    (kept,) = doc["annotations"]
    assert (kept["type"], kept["start"], kept["text"]) == ("Comment", unix(0.6), "wobbly")
    counts = doc["memory"]["meta"]["entity_annotations"]
    assert (counts["documents"], counts["episodic"], counts["unread"]) == (12, 1, 1)


def test_over_rest_the_labels_are_shown_where_the_entities_are(tmp_path):
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path))) as client:
        files = [(name, (name, data)) for name, data in neem(ontology_notes(n_filler=50)).items()]
        r = client.post("/memories/import", files=files)
        assert r.status_code == 201, r.text
        mid = r.json()["id"]
        assert client.get(f"/memories/{mid}/annotations").json()["total"] == 0
        head = client.get(f"/memories/{mid}").json()
        assert head["counts"].get("annotations", 0) == 0
        assert head["meta"]["type_labels"]["Cup"]["label"] == "cup"
        timeline = client.get(f"/analytics/memories/{mid}/timeline").json()
        assert timeline["object_labels"] == {"Cup_1": {"label": "the blue cup"}}
        (act,) = [a for a in timeline["actions"] if a["id"] == "Act_1"]
        assert act["comment"] == "first pick-up of the day"
        exported = client.get(f"/memories/{mid}/export").json()
        assert exported["annotations"] == [] and exported["objects"][0]["label"] == "the blue cup"
        # what the memory page compared before: "0 of 3147 annotations matched"
        agreement = client.get(f"/memories/{mid}/agreement", params={"annotation": "Annotation", "derived": "Grasping"})
        assert agreement.status_code == 200, agreement.text
        assert agreement.json()["annotations"] == 0


@pytest.mark.parametrize("value_key", ["v", "o"])
def test_either_value_key_is_read(value_key):
    notes = [{"s": NEEM_NS + "Cup_1", "p": RDFS + "label", value_key: "mug"}]
    doc, _ = import_files(neem(notes))
    assert doc["objects"][0]["label"] == "mug" and doc["annotations"] == []
