"""Fuzz targets for the importers (JSON v1, KnowRob OWL, `.npz` parts, compressed ROS bags and
zipped/tarred bag folders) and their strategies.

Each target takes bytes and goes the whole way a REST upload goes - decode or import, screen,
validate, derive - and fails only when something other than a refusal escapes: an
`InvalidMemory` (a 4xx problem) or a valid memory are both fine, any other exception is a crash
(a 500). The strategies mutate valid seeds (bit flips, byte insertions and deletions, splices of
other seeds, structural JSON replacements) so that the inputs stay close enough to the formats
to reach the parsers. The bag seeds have compressed chunks (ROS 1 bz2 and lz4, MCAP zstd and
lz4) and the archive seeds are a zip and a tar.gz of a bag folder; bombs of each (a chunk or
member of zeros far past `BAG_LIMITS`) are seeds too, so mutations of them probe the byte budget.
`tests/test_fuzz.py` runs them briefly in the suite; `bench/fuzz.py` runs them for as long as it
is told and reports each target's peak memory per input.
"""

from __future__ import annotations

import copy
import io
import json
import tarfile
import tempfile
import zipfile
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

import parsers
from memories.npz import read_npz
from memories.validation import InvalidMemory, Limits, loads, parse_memory
from service import pipeline
from tests.factories import memory_doc

LIMITS = Limits(max_samples=100_000, max_xml_entity_bytes=1 << 20)
NPZ_BUDGET = 16 << 20
#: what a fuzzed bag or archive may decompress to: bombs are refused within these
BAG_LIMITS = Limits(
    max_samples=100_000,
    max_decompressed_bytes=32 << 20,
    max_decompression_ratio=100.0,
    decompression_allowance=8 << 20,
    max_chunk_bytes=16 << 20,
    max_archive_members=64,
)
#: how far a bomb seed expands (past the chunk bound, and the ratio budget of its small size)
BOMB_BYTES = 24 << 20

OWL_SEED = b"""<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE rdf:RDF [
    <!ENTITY owl "http://www.w3.org/2002/07/owl#" >
    <!ENTITY xsd "http://www.w3.org/2001/XMLSchema#" >
    <!ENTITY knowrob "http://knowrob.org/kb/knowrob.owl#" >
    <!ENTITY log "http://knowrob.org/kb/cram_log.owl#" >
]>
<rdf:RDF xmlns="http://knowrob.org/kb/cram_log.owl#" xml:base="http://knowrob.org/kb/cram_log.owl"
     xmlns:owl="http://www.w3.org/2002/07/owl#" xmlns:xsd="http://www.w3.org/2001/XMLSchema#"
     xmlns:knowrob="http://knowrob.org/kb/knowrob.owl#" xmlns:rdfs="http://www.w3.org/2000/01/rdf-schema#"
     xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#" xmlns:log="http://knowrob.org/kb/cram_log.owl#">
    <owl:Ontology rdf:about="http://knowrob.org/kb/cram_log.owl"/>
    <owl:Class rdf:about="&knowrob;TimePoint"/>
    <owl:namedIndividual rdf:about="&log;CRAMAction_A1">
        <rdf:type rdf:resource="&knowrob;CRAMAction"/>
        <knowrob:taskContext rdf:datatype="&xsd;string">PERFORM-ACTION-DESIGNATOR</knowrob:taskContext>
        <knowrob:startTime rdf:resource="&log;timepoint_1396512432"/>
        <knowrob:endTime rdf:resource="&log;timepoint_1396512440"/>
        <knowrob:subAction rdf:resource="&log;PerceiveObject_B2"/>
        <knowrob:objectActedOn rdf:resource="&log;Cup_C3"/>
    </owl:namedIndividual>
    <owl:namedIndividual rdf:about="&log;PerceiveObject_B2">
        <rdf:type rdf:resource="&knowrob;PerceiveObject"/>
        <knowrob:startTime rdf:resource="&log;timepoint_1396512433"/>
        <knowrob:endTime rdf:resource="&log;timepoint_1396512435"/>
        <knowrob:eventFailure rdf:resource="&log;ObjectNotFound_D4"/>
        <knowrob:taskSuccess rdf:datatype="&xsd;boolean">false</knowrob:taskSuccess>
    </owl:namedIndividual>
    <owl:namedIndividual rdf:about="&log;ObjectNotFound_D4">
        <rdf:type rdf:resource="&knowrob;ObjectNotFound"/>
        <knowrob:startTime rdf:resource="&log;timepoint_1396512434"/>
    </owl:namedIndividual>
    <owl:namedIndividual rdf:about="&log;Cup_C3"><rdf:type rdf:resource="&knowrob;Cup"/></owl:namedIndividual>
    <owl:namedIndividual rdf:about="&log;timepoint_1396512432">
        <rdf:type rdf:resource="&knowrob;TimePoint"/>
    </owl:namedIndividual>
</rdf:RDF>
"""


def json_seed() -> bytes:
    return json.dumps(memory_doc("fuzz")).encode()


def npz_seed() -> bytes:
    buf = io.BytesIO()
    t = np.linspace(0.0, 20.0, 21)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))
    np.savez_compressed(buf, **{"p/t": t, "p/position": np.zeros((21, 3)), "p/orientation": q})
    return buf.getvalue()


# ------------------------------------------------------------------------------ targets
def ingest_json(data: bytes) -> None:
    """Decode, validate and derive a v1 upload (what `POST /memories` does before storing)."""
    try:
        memory = parse_memory(loads(data), limits=LIMITS)
    except InvalidMemory:
        return
    parsers.derive(memory)


def ingest_owl(data: bytes) -> None:
    """Screen, import, validate and derive a KnowRob OWL log (`POST /memories/import`)."""
    try:
        memory = pipeline.imported("knowrob-owl", {"log.owl": data}, limits=LIMITS)
    except InvalidMemory:
        return
    parsers.derive(memory)


NPZ_DOC = {
    "format": "robomemory/1",
    "memory": {"id": "npz", "name": "npz", "start": 0.0, "end": 20.0, "time_origin": "episode"},
    "poses": [{"frame": "base", "parent": "map", "npz": "p"}],
}


def ingest_npz(data: bytes) -> None:
    """Read an `.npz` part and validate the memory naming it (multipart `POST /memories`)."""
    try:
        arrays = read_npz(data, "a.npz", NPZ_BUDGET)
        memory = parse_memory(copy.deepcopy(NPZ_DOC), arrays, limits=LIMITS)
    except InvalidMemory:
        return
    parsers.derive(memory)


def _tf(ros1: bool) -> list:
    from tests import bags

    m = bags.Messages(ros1)
    return [
        ("/tf", int((1 + k) * 1e9), m.tf_message([bags.Tf(1.0 + k, "map", "base", (k, 0, 0), (0, 0, 0, 1))]))
        for k in range(8)
    ]


@cache
def bag_seeds() -> dict[str, bytes]:
    """Small valid bags with compressed chunks, and bombs of each codec."""
    from tests import bags

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        plain = bags.write_bag(d / "plain", "mcap", _tf(False))
        files = {
            "bz2.bag": bags.compressed_ros1_bag(d / "bz2", "bz2", _tf(True), chunk_bytes=300),
            "lz4.bag": bags.compressed_ros1_bag(d / "lz4", "lz4", _tf(True), chunk_bytes=300),
            "zstd.mcap": bags.mcap_chunked(plain, d / "zstd.mcap", "zstd"),
            "lz4.mcap": bags.mcap_chunked(plain, d / "lz4.mcap", "lz4"),
            "bomb-bz2.bag": bags.ros1_bomb(d / "bomb-bz2", "bz2", BOMB_BYTES),
            "bomb-lz4.bag": bags.ros1_bomb(d / "bomb-lz4", "lz4", BOMB_BYTES),
            "bomb-zstd.mcap": bags.mcap_bomb(d, "zstd", BOMB_BYTES),
            "bomb-lz4.mcap": bags.mcap_bomb(d, "lz4", BOMB_BYTES),
        }
        return {name: path.read_bytes() for name, path in files.items()}


@cache
def archive_seeds() -> dict[str, bytes]:
    """A bag folder zipped and tarred (gz), and archives of zero files past the budget."""
    seeds = bag_seeds()
    folder = {"run/run_0.mcap": seeds["zstd.mcap"]}
    zeros = {f"run/z{k}.db3": bytes(BOMB_BYTES // 4) for k in range(4)}
    out = {}
    for label, members in (("", folder), ("bomb-", zeros)):
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for name, data in members.items():
                z.writestr(name, data)
        out[f"{label}bag.zip"] = buf.getvalue()
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as t:
            for name, data in members.items():
                info = tarfile.TarInfo(name)
                info.size = len(data)
                t.addfile(info, io.BytesIO(data))
        out[f"{label}bag.tar.gz"] = buf.getvalue()
    return out


def ingest_bag(data: bytes) -> None:
    """Import a (mutated) compressed bag, or a zipped or tarred bag folder, as a raw body of
    `POST /memories/import?format=rosbag` is imported (its kind from its first bytes)."""
    try:
        memory = pipeline.imported("rosbag", {"upload": data}, limits=BAG_LIMITS)
    except InvalidMemory:
        return
    parsers.derive(memory)


TARGETS: dict[str, tuple[Callable[[bytes], None], Callable[[], bytes]]] = {
    "json": (ingest_json, json_seed),
    "owl": (ingest_owl, lambda: OWL_SEED),
    "npz": (ingest_npz, npz_seed),
    "bag": (ingest_bag, lambda: bag_seeds()["bz2.bag"]),
    "archive": (ingest_bag, lambda: archive_seeds()["bag.zip"]),
}


# ------------------------------------------------------------------------------ strategies
@st.composite
def mutated(draw: st.DrawFn, seed: bytes, max_edits: int = 8) -> bytes:
    """`seed` with a few random byte edits (flip, set, insert, delete, duplicate a slice)."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(0, max_edits))):
        if not data:
            data.extend(draw(st.binary(min_size=1, max_size=16)))
            continue
        i = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(("flip", "set", "insert", "delete", "dup")))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            data[i] = draw(st.sampled_from(b'\x00"\\{}[]<>&;%:,0123456789eE.-+ \xff\xc3'))
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=32))
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 64))]
        else:
            j = draw(st.integers(i, min(len(data), i + 256)))
            data[i:i] = data[i:j]
    return bytes(data)


JSON_LEAVES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["\ud800", "\x00", "..", ".", "x" * 300, "robomemory/1", "start"]),
)
JSON_VALUES = st.recursive(
    JSON_LEAVES,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def structured_json(draw: st.DrawFn) -> bytes:
    """A valid v1 document with a few subtrees replaced by arbitrary JSON values."""
    doc: Any = memory_doc("fuzz")
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(_paths(doc)))
        value = draw(JSON_VALUES)
        if not path:
            doc = value
            continue
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = value
    try:
        return json.dumps(doc, allow_nan=True).encode("utf-8", "surrogatepass")
    except (TypeError, ValueError):
        return b"{}"


def inputs(name: str) -> st.SearchStrategy[bytes]:
    """What to feed target `name`: mutations of its seed (and structural ones for JSON)."""
    seed = TARGETS[name][1]()
    strategy = mutated(seed)
    if name in ("bag", "archive"):
        seeds = sorted((bag_seeds() if name == "bag" else archive_seeds()).items())
        strategy = st.sampled_from([data for _, data in seeds]).flatmap(mutated)
    if name == "json":
        strategy = st.one_of(strategy, structured_json(), mutated(seed, 2).map(lambda b: b[: len(b) // 2]))
    if name == "owl":
        entities = st.sampled_from(
            [
                b'<!ENTITY a "&b;&b;">',
                b'<!ENTITY b SYSTEM "file:///etc/passwd">',
                b'<!ENTITY % p "x">',
                b'<!ENTITY c "' + b"x" * 5000 + b'">',
            ]
        )
        strategy = st.one_of(strategy, entities.map(lambda e: seed.replace(b"]>", e + b"\n]>", 1)))
    return strategy
