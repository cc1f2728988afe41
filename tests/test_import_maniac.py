"""MANIAC key-frame graphs: time, centroid samples, contact intervals, segments -> objects,
pixel graphs, pointed problems, `POST /memories/import?format=maniac-graphml` and
`robomemory load DIR`. Hand-written graphs; the real training split is in
tests/test_maniac_recognition.py."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from memories.importers.maniac_graphml import METRES_PER_PIXEL, action_label, import_files, import_maniac
from memories.store.base import MemoryFilter
from memories.store.sqlite import SQLiteStore
from memories.validation import InvalidMemory, parse_memory
from parsers.spatial.derive import esec_from_memory
from parsers.spatial.esec import project
from service.app import create_app
from service.cli import app as cli
from service.config import Settings

NAME = "CHOPPING_SECs/Chopping_99/GraphML.xml"


def graphml(objects: dict[str, str], frames: list[tuple[int, dict[str, tuple], set[tuple[str, str]]]]) -> bytes:
    """A GraphML.xml: `objects` segment id -> label ("null" allowed); per key frame its ID, the
    visible segments' centroids and the touching pairs (every other visible pair is
    NoConnection)."""
    out = ["<?xml version='1.0' encoding='UTF-8'?>", "<GraphML>", "  <ReplaceObject>"]
    out += [f'    <Object id="{i}" obj="{label}"/>' for i, label in objects.items()]
    out.append("  </ReplaceObject>")
    for frame, nodes, touching in frames:
        out.append(f' <KeyFrame ID="{frame}">')
        for i, (x, y, z) in nodes.items():
            out.append(f'  <Node pos_X="{x}" pos_Y="{y}" pos_Z="{z}" type="Unknown" id="{i}"/>')
        ids = list(nodes)
        for a in range(len(ids)):
            for b in range(a + 1, len(ids)):
                pair = (ids[a], ids[b])
                rel = "Touching" if pair in touching or pair[::-1] in touching else "NoConnection"
                out.append(f'  <Edge target="{ids[b]}" relation="{rel}" source="{ids[a]}"/>')
        out.append(" </KeyFrame>")
    out.append("</GraphML>")
    return "\n".join(out).encode()


#: a hand (2, split into segments 2 and 7 that touch) takes a knife (3, two segments 3 and 4)
#: lying on an unlabelled table segment (5), cuts a cucumber (6) and leaves; segment 8 is a
#: second unlabelled segment
LABELS = {"2": "Hand", "7": "Hand", "3": "Knife", "4": "Knife", "5": "null", "6": "Cucumber", "8": "null"}
TABLE, KNIFE, KNIFE2, CUC, NULL2 = (0.0, 0.2, 1.0), (0.1, 0.1, 0.9), (0.12, 0.1, 0.9), (-0.1, 0.1, 0.9), (0.4, 0.2, 1.1)
HAND, HAND2 = (0.3, -0.1, 0.7), (0.32, -0.1, 0.7)
DEMO = [
    (30, {"3": KNIFE, "4": KNIFE2, "5": TABLE, "6": CUC, "8": NULL2}, {("3", "4"), ("3", "5"), ("6", "5"), ("5", "8")}),
    (
        60,
        {"2": HAND, "3": KNIFE, "4": KNIFE2, "5": TABLE, "6": CUC, "7": HAND2, "8": NULL2},
        {("2", "7"), ("3", "4"), ("3", "5"), ("6", "5"), ("5", "8")},
    ),
    (
        90,
        {"2": KNIFE, "3": KNIFE, "4": KNIFE2, "5": TABLE, "6": CUC, "7": KNIFE, "8": NULL2},
        {("2", "7"), ("2", "3"), ("3", "4"), ("3", "5"), ("6", "5"), ("5", "8")},
    ),
    (
        120,
        {"2": (0.1, -0.1, 0.9), "3": (0.1, -0.1, 0.9), "4": (0.12, -0.1, 0.9), "5": TABLE, "6": CUC, "8": NULL2},
        {("2", "3"), ("3", "4"), ("6", "5"), ("5", "8")},
    ),  # segment 7 occluded
    (
        150,
        {
            "2": (-0.1, 0.05, 0.9),
            "3": (-0.1, 0.05, 0.9),
            "4": (-0.08, 0.05, 0.9),
            "5": TABLE,
            "6": CUC,
            "7": HAND2,
            "8": NULL2,
        },
        {("2", "7"), ("2", "3"), ("3", "4"), ("3", "6"), ("6", "5"), ("5", "8")},
    ),
    (
        180,
        {"2": KNIFE, "3": KNIFE, "4": KNIFE2, "5": TABLE, "6": CUC, "7": HAND2, "8": NULL2},
        {("2", "7"), ("2", "3"), ("3", "4"), ("3", "5"), ("6", "5"), ("5", "8")},
    ),
    (
        210,
        {"2": HAND, "3": KNIFE, "4": KNIFE2, "5": TABLE, "6": CUC, "7": HAND2, "8": NULL2},
        {("2", "7"), ("3", "4"), ("3", "5"), ("6", "5"), ("5", "8")},
    ),
    (
        240,
        {"3": KNIFE, "4": KNIFE2, "5": TABLE, "6": CUC, "8": NULL2},
        {("3", "4"), ("3", "5"), ("6", "5"), ("5", "8")},
    ),
]


@pytest.fixture(scope="module")
def doc():
    return import_maniac(graphml(LABELS, DEMO), NAME)


def objects_of(doc) -> dict[str, dict]:
    return {o["id"]: o for o in doc["objects"] if o["type"] != "Segment"}


def test_time_nodes_and_header(doc):
    head = doc["memory"]
    assert head["start"] == 1.0 and head["end"] == 8.0 and head["time_origin"] == "episode"
    assert head["name"] == "Chopping_99" and "id" not in head  # the pipeline's content id
    meta = head["meta"]
    assert meta["label"] == "Chopping" and meta["coordinates"] == "camera" and meta["up"] == "-y"
    assert meta["sampling"] == "key-frames" and meta["key_frames"] == 8
    hand = next(g for g in doc["geometry"] if g["object"] == "seg_2")
    assert hand["t"] == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0] and hand["centroid"][0] == list(HAND)
    assert doc["annotations"] == [
        {"id": "demo_label", "type": "Chopping", "start": 1.0, "end": 8.0, "source": "MANIAC folder"}
    ]
    parse_memory(doc)  # a valid v1 document


def test_segments_with_one_label_that_stay_together_are_one_object(doc):
    objects = objects_of(doc)
    assert objects["hand_1"]["parts"] == ["seg_2", "seg_7"] and objects["hand_1"]["type"] == "Hand"
    assert objects["knife_1"]["parts"] == ["seg_3", "seg_4"]
    # unlabelled segments are never merged, though 5 and 8 touch throughout
    assert objects["unknown_1"]["parts"] == ["seg_5"] and objects["unknown_2"]["parts"] == ["seg_8"]
    assert objects["unknown_1"]["type"] == "Unknown"
    assert doc["memory"]["meta"]["hands"] == ["hand_1"]
    segment = next(o for o in doc["objects"] if o["id"] == "seg_5")
    assert segment == {"id": "seg_5", "type": "Segment", "label": None, "segment": "5"}


def test_same_label_objects_that_meet_or_part_stay_two():
    """A cup put on a cup touches it only at the end; a box taken off a box only at the start."""
    frames = [
        (10, {"1": (0, 0, 1), "2": (0.3, 0, 1), "3": (0, 0.1, 1), "4": (0, 0.2, 1)}, {("3", "4")}),
        (20, {"1": (0.2, -0.1, 1), "2": (0.3, 0, 1), "3": (0, 0.1, 1), "4": (0.2, 0.2, 1)}, set()),
        (30, {"1": (0.3, -0.1, 1), "2": (0.3, 0, 1), "3": (0, 0.1, 1), "4": (0.2, 0.2, 1)}, {("1", "2")}),
    ]
    doc = import_maniac(graphml({"1": "Cup", "2": "Cup", "3": "Box", "4": "Box"}, frames))
    assert sorted(o["parts"][0] for o in objects_of(doc).values() if len(o["parts"]) == 1) == [
        "seg_1",
        "seg_2",
        "seg_3",
        "seg_4",
    ]


def test_touching_holds_until_the_next_key_frame_without_it(doc):
    contacts = {tuple(c["objects"]): c["intervals"] for c in doc["contacts"]}
    # key frames 90..180 (occluded segment 7 at 120 says nothing), then gone at 210
    assert contacts[("seg_2", "seg_3")] == [[3.0, 209 / 30]]
    assert contacts[("seg_2", "seg_7")] == [[2.0, 239 / 30]]  # both gone at 240
    assert contacts[("seg_3", "seg_5")] == [[1.0, 119 / 30], [6.0, 8.0]]  # to the last key frame
    assert contacts[("seg_3", "seg_6")] == [[5.0, 179 / 30]]


def test_an_occlusion_followed_by_no_contact_ends_the_contact():
    frames = [
        (30, {"1": (0, 0, 1), "2": (0, 0.1, 1)}, {("1", "2")}),
        (60, {"1": (0, 0, 1)}, set()),
        (90, {"1": (0, 0, 1), "2": (0.5, 0.1, 1)}, set()),
    ]
    doc = import_maniac(graphml({"1": "Cup", "2": "Box"}, frames))
    assert doc["contacts"] == [{"objects": ["seg_1", "seg_2"], "intervals": [[1.0, 59 / 30]]}]


def test_pixel_graphs_become_metres_in_camera_axes():
    frames = [(30, {"1": (100.0, 200.0, 0.0), "2": (120.0, 200.0, 0.0)}, set())]
    doc = import_maniac(graphml({"1": "Cup", "2": "Box"}, frames))
    meta = doc["memory"]["meta"]
    assert meta["coordinates"] == "image" and meta["metres_per_pixel"] == METRES_PER_PIXEL
    cup = next(g for g in doc["geometry"] if g["object"] == "seg_1")
    # pos_X is the image row (down = +y), pos_Y the column (+x)
    assert cup["centroid"] == [[200.0 * METRES_PER_PIXEL, 100.0 * METRES_PER_PIXEL, 0.0]]


def test_chain_of_the_graph(doc):
    memory = parse_memory(doc)
    chain = esec_from_memory(memory)[0]["esec"]
    assert chain["roles"] == {"H": "hand_1", "M": "knife_1", "P": "unknown_1", "S": "cucumber_1"}
    sec = project(chain, ("touching",))
    rows = {tuple(r): k for k, r in enumerate(sec["rows"])}
    # grasp at 3 s, off the table at 4 s, cut at 5 s, back at 6 s, release at 7 s, hand gone
    assert sec["times"] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    assert sec["touching"][rows["H", "M"]] == ["A", "N", "T", "T", "T", "T", "N", "A"]
    assert sec["touching"][rows["M", "P"]] == ["T", "T", "T", "N", "N", "T", "T", "T"]
    assert sec["touching"][rows["M", "S"]] == ["N", "N", "N", "N", "T", "N", "N", "N"]


@pytest.mark.parametrize(
    ("data", "pointer"),
    [
        (b"<GraphML><KeyFrame ID='x'/></GraphML>", "/KeyFrame/0/ID"),
        (b"<GraphML><KeyFrame ID='2'/><KeyFrame ID='1'/></GraphML>", "/KeyFrame/1/ID"),
        (
            b"<GraphML><KeyFrame ID='2'><Node id='1' pos_X='a' pos_Y='0' pos_Z='0'/></KeyFrame></GraphML>",
            "/KeyFrame/0/Node/0/pos_X",
        ),
        (b"<GraphML></GraphML>", "/KeyFrame"),
        (b"<rdf:RDF/>", ""),
        (b"<GraphML><KeyFrame", ""),
        (b'<!DOCTYPE x [<!ENTITY a "aaaa">]><GraphML/>', ""),
    ],
)
def test_bad_graphs_are_pointed(data, pointer):
    with pytest.raises(InvalidMemory) as err:
        import_files({"GraphML.xml": data})
    assert [p.pointer for p in err.value.problems] == [pointer]


def test_action_labels_of_folders():
    assert action_label("PUT_ON_TOP_SECs") == "PutOnTop" and action_label("TAKE_DOWN_SECs") == "TakeDown"
    assert import_maniac(graphml(LABELS, DEMO[:2]), "Chopping_99/GraphML.xml")["annotations"] == []


def test_import_over_rest_and_nothing_stored_on_bad_input(tmp_path):
    store = SQLiteStore(tmp_path / "store")
    with TestClient(create_app(Settings(), store)) as client:
        body = graphml(LABELS, DEMO)
        r = client.post(
            f"/memories/import?format=maniac-graphml&filename={NAME}",
            headers={"Content-Type": "application/octet-stream"},
            content=body,
        )
        assert r.status_code == 201, r.text
        memory_id = r.json()["id"]
        assert client.get(f"/memories/{memory_id}").json()["name"] == "Chopping_99"
        chain = client.get(f"/memories/{memory_id}/esec").json()["items"][0]["esec"]
        assert chain["roles"]["M"] == "knife_1"
        again = client.post(
            "/memories/import?format=maniac-graphml&filename=elsewhere.xml",
            headers={"Content-Type": "application/octet-stream"},
            content=body,
        )
        assert again.status_code == 409  # the same bytes are the same memory
        bad = client.post(
            "/memories/import?format=maniac-graphml",
            headers={"Content-Type": "application/octet-stream"},
            content=b"<GraphML></GraphML>",
        )
        assert bad.status_code == 422 and bad.json()["errors"][0]["pointer"] == "/KeyFrame"
        assert client.get("/memories").json()["total"] == 1


def test_load_a_tree_of_demos(tmp_path):
    for folder, demo, frames in (("CHOPPING_SECs", "Chopping_01", DEMO), ("CUTTING_SECs", "Cutting_01", DEMO[:6])):
        (tmp_path / "training" / folder / demo).mkdir(parents=True)
        (tmp_path / "training" / folder / demo / "GraphML.xml").write_bytes(graphml(LABELS, frames))
    store = str(tmp_path / "store")
    result = CliRunner().invoke(cli, ["load", str(tmp_path / "training"), "--store", store])
    assert result.exit_code == 0, result.output
    heads, total = SQLiteStore(tmp_path / "store").list_headers(MemoryFilter(), 0, 10)
    assert total == 2 and sorted(h["name"] for h in heads) == ["Chopping_01", "Cutting_01"]
    assert sorted(h["meta"]["label"] for h in heads) == ["Chopping", "Cutting"]
