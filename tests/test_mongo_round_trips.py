"""Round trips to MongoDB, counted with pymongo's command monitoring (SecantusDB as the server):
a pose lookup through a 5-level chain costs ONE round trip cold, its consistency check included
(one `find` of the buckets of the generation the service's header named: buckets of a generation
are written before a header names it and deleted only after no header does, so finding them all
proves the version), and none warm, where KnowRob's one-document-per-sample layout asks once per
level, warm or cold.

"Warm" means inside one version pin: a `PoseService` serves the revision it was built on. What
makes another process's write visible is the revision check a caller makes at the start of each
read (the service does it once per request, `service.state.memory_key`): a warm HTTP lookup is
that one point read of the header and nothing else. Zero round trips across requests would need
a change-stream watcher, which learns of a write some time after it committed, so the next read
through another process could still answer the old version (see docs/SCALING.md).

Write concern and read preference come from the store URL."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pymongo import monitoring

from memories.poses import PoseService
from memories.store.base import MemoryFilter, MemoryNotFound, Replaced, reread
from memories.store.mongo import MongoStore
from memories.validation import parse_memory
from service.app import create_app
from service.config import Settings
from tests.conftest import MongoServer, fresh_database_name, secantus
from tests.factories import memory_doc

pytestmark = pytest.mark.mongo
DEPTH = 5
HZ = 10.0
SECONDS = 120.0


class Commands(monitoring.CommandListener):
    """The commands a client sent, as (command, collection): one command = one round trip."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, str]] = []

    def started(self, event: monitoring.CommandStartedEvent) -> None:
        self.sent.append((event.command_name, str(event.command.get(event.command_name))))

    def succeeded(self, event: monitoring.CommandSucceededEvent) -> None:
        pass

    def failed(self, event: monitoring.CommandFailedEvent) -> None:
        pass

    def reset(self, collections: tuple[str, ...] | None = None) -> list[tuple[str, str]]:
        """The commands since the last reset (of `collections` only, if given)."""
        sent, self.sent = self.sent, []
        return [c for c in sent if collections is None or c[1] in collections]


def chain_doc() -> dict:
    """f0 below map, f1 below f0, ... f4: a 5-level chain, each level moving."""
    t = np.arange(0.0, SECONDS, 1.0 / HZ)
    poses = []
    for k in range(DEPTH):
        position = np.c_[np.sin(t + k), np.cos(t * 0.5 + k), np.full_like(t, 0.1 * k)]
        angle = 0.3 * np.sin(t * 0.2 + k)
        orientation = np.c_[np.zeros_like(t), np.zeros_like(t), np.sin(angle / 2), np.cos(angle / 2)]
        parent = "map" if k == 0 else f"f{k - 1}"
        poses.append(
            {
                "frame": f"f{k}",
                "parent": parent,
                "t": t.tolist(),
                "position": position.tolist(),
                "orientation": orientation.tolist(),
            }
        )
    return {
        "format": "robomemory/1",
        "memory": {"id": "chain", "name": "5-level chain", "start": 0.0, "end": float(t[-1])},
        "poses": poses,
    }


#: what a pose lookup reads: headers and buckets (the heartbeat's `owners` / `staging` traffic
#: runs on its own clock and is no part of a lookup)
LOOKUP = ("memories", "buckets")


def chain_doc_at(x: float) -> dict:
    """The chain with its root level moved by x along map's x axis (a different version)."""
    doc = chain_doc()
    for row in doc["poses"][0]["position"]:
        row[0] += x
    return doc


@pytest.fixture()
def monitored(secantus_server: MongoServer) -> Iterator[tuple[MongoStore, Commands]]:
    commands = Commands()
    store = MongoStore(secantus_server.url(fresh_database_name()), event_listeners=[commands])
    store.put_memory(parse_memory(chain_doc()), {})
    commands.reset()
    try:
        yield store, commands
    finally:
        store._client.drop_database(store._db.name)
        store.close()


@pytest.fixture()
def other(monitored: tuple[MongoStore, Commands]) -> Iterator[MongoStore]:
    """Another store object on the same database: another server process, as far as the
    monitored one can tell (it shares nothing with it but the server)."""
    store = MongoStore(monitored[0]._url)
    try:
        yield store
    finally:
        store.close()


def knowrob_layout(store: MongoStore, doc: dict):
    """KnowRob's `tf` collection: one document per sample, indexed on (frame, time), the parent
    named in each; a lookup walks up one query per level."""
    coll = store._db["knowrob_tf"]
    rows = [
        {"frame": e["frame"], "parent": e["parent"], "t": t, "p": p, "q": q}
        for e in doc["poses"]
        for t, p, q in zip(e["t"], e["position"], e["orientation"], strict=True)
    ]
    coll.insert_many(rows)
    coll.create_index([("frame", 1), ("t", -1)])

    def lookup(frame: str, t: float, target: str = "map") -> list[dict]:
        levels = []
        while frame != target:
            d = next(coll.find({"frame": frame, "t": {"$lte": t}}).sort("t", -1).limit(1), None)
            if d is None:
                break
            levels.append(d)
            frame = d["parent"]
        return levels

    return lookup


def test_a_five_level_lookup_is_one_round_trip_cold_and_none_warm(monitored):
    store, commands = monitored
    service = PoseService(store, "chain")
    assert commands.reset(LOOKUP) == [("find", "memories")], "the frame tree: one read of the header"
    t = 61.23
    cold = service.pose("f4", t, "map", "step")
    assert commands.reset(LOOKUP) == [("find", "buckets")], "every level's bucket and the version check: ONE command"
    warm = service.pose("f4", t + 0.31, "map", "step")
    again = service.pose("f4", t, "map", "linear")
    assert commands.reset(LOOKUP) == [], "warm lookups never touch the server"
    assert cold.position != warm.position and again.time == t

    lookup = knowrob_layout(store, chain_doc())
    commands.reset()
    levels = lookup("f4", t)
    assert [d["frame"] for d in levels] == ["f4", "f3", "f2", "f1", "f0"]
    assert commands.reset(("knowrob_tf",)) == [("find", "knowrob_tf")] * DEPTH, "KnowRob's layout: one per level"
    lookup("f4", t)
    assert len(commands.reset(("knowrob_tf",))) == DEPTH, "and as many again when warm: nothing is cached"


def test_the_one_cold_round_trip_proves_the_version(monitored, other):
    """A replace or a delete through another process between the frame tree and the cold lookup:
    the one `find` finds the buckets of the service's generation gone, so the lookup refuses
    (`Replaced`) instead of answering from another version, and a fresh service answers the new
    one. Inside one version pin, warm lookups answer that version without asking (the rule)."""
    store, commands = monitored
    t = 61.23
    service = PoseService(store, "chain")
    before = service.pose("f0", t, "map").position
    other.put_memory(parse_memory(chain_doc_at(10.0)), {}, replace=True)
    commands.reset()
    assert service.pose("f0", t, "map").position == before, "warm: the pinned version, no command"
    assert commands.reset(LOOKUP) == []
    with pytest.raises(Replaced):
        service.pose("f4", t, "map")  # f4's buckets are not cached: cold
    assert commands.reset(LOOKUP) == [("find", "buckets")] and service.replaced

    moved = reread(lambda: PoseService(store, "chain").pose("f0", t, "map"))
    assert moved.position[0] == pytest.approx(before[0] + 10.0)

    fresh = PoseService(store, "chain")
    assert other.delete_memory("chain")
    with pytest.raises(Replaced):
        fresh.pose("f4", t, "map")
    with pytest.raises(MemoryNotFound):
        PoseService(store, "chain")


def test_a_warm_request_is_one_revision_check_and_sees_the_other_process_write(monitored, other):
    """Over HTTP a request starts with the memory's revision (a point read of one header field):
    that check is the whole store traffic of a warm pose request, and it is what makes a replace
    through another process visible in the very next request."""
    store, commands = monitored
    at = {"frame": "f0", "at": 61.23, "relative_to": "map"}
    with TestClient(create_app(Settings(), store)) as c:
        first = c.get("/memories/chain/pose", params=at)
        assert first.status_code == 200, first.text
        commands.reset()
        assert c.get("/memories/chain/pose", params=at).json() == first.json()
        assert commands.reset(LOOKUP) == [("find", "memories")], "warm: the revision check only"

        other.put_memory(parse_memory(chain_doc_at(10.0)), {}, replace=True)
        moved = c.get("/memories/chain/pose", params=at).json()
        assert moved["position"][0] == pytest.approx(first.json()["position"][0] + 10.0)
        sent = commands.reset(LOOKUP)
        assert sent == [("find", "memories"), ("find", "memories"), ("find", "buckets")], (
            "cold, new version: revision check, frame tree, one bucket read"
        )


def test_a_consistent_read_pins_every_part_with_two_header_reads(monitored, other):
    """`consistent` reads the header once before (pinning every generation) and once after (no
    commit between), not around each part; a replace through another process in the middle
    makes it read again, so the answer is one version whole."""
    store, commands = monitored
    doc = memory_doc("pinned")
    store.put_memory(parse_memory(doc), {})
    commands.reset()

    def read() -> tuple:
        return store.header("pinned"), store.items("pinned", "objects"), store.items("pinned", "events")

    head, objects, events = store.consistent("pinned", read)
    assert head["name"] == doc["memory"]["name"] and len(events) == len(doc["events"])
    sent = commands.reset(LOOKUP + ("items_objects", "items_events"))
    assert sent == [("find", "memories"), ("find", "items_objects"), ("find", "items_events"), ("find", "memories")]

    renamed = memory_doc("pinned")
    renamed["memory"]["name"] = "the other version"
    renamed["events"] = renamed["events"][:1]
    replaced: list[bool] = []

    def racing() -> tuple:
        objects = store.items("pinned", "objects")
        if not replaced:  # between two parts of the first attempt
            other.put_memory(parse_memory(renamed), {}, replace=True)
            replaced.append(True)
        return store.header("pinned"), objects, store.items("pinned", "events")

    head, objects, events = store.consistent("pinned", racing)
    assert head["name"] == "the other version" and len(events) == 1


def test_a_batch_over_the_whole_chain_is_one_round_trip(monitored):
    store, commands = monitored
    service = PoseService(store, "chain")
    commands.reset()
    path = service.poses("f4", np.linspace(1.0, SECONDS - 1.0, 5_000), "map")
    assert len(path) == 5_000 and commands.reset(LOOKUP) == [("find", "buckets")]


def test_write_concern_and_read_preference_come_from_the_store_url(secantus_server: MongoServer):
    url = secantus_server.url(fresh_database_name()) + "?w=majority&journal=true&readPreference=secondaryPreferred"
    store = MongoStore(url)
    try:
        assert store._db.write_concern.document == {"w": "majority", "j": True}
        assert store._db.read_preference.mongos_mode == "secondaryPreferred"
        for coll in (store._headers, store._buckets, store._coll("events")):
            assert coll.write_concern.document == {"w": "majority", "j": True}
        store.put_memory(parse_memory(chain_doc()), {})
        assert store.revision("chain") is not None
    finally:
        store._client.drop_database(store._db.name)
        store.close()


class Wire(monitoring.CommandListener):
    """Every command a client sent, whole (its write concern and read preference included)."""

    def __init__(self) -> None:
        self.sent: list[dict[str, Any]] = []

    def started(self, event: monitoring.CommandStartedEvent) -> None:
        self.sent.append({"command": event.command_name, **event.command})

    def succeeded(self, event: monitoring.CommandSucceededEvent) -> None:
        pass

    def failed(self, event: monitoring.CommandFailedEvent) -> None:
        pass

    def reset(self) -> list[dict[str, Any]]:
        sent, self.sent = self.sent, []
        return sent


@pytest.fixture(scope="module")
def replica_set(tmp_path_factory: pytest.TempPathFactory) -> Iterator[MongoServer]:
    """SecantusDB as the primary of a one-node replica set: pymongo sends read preferences
    there (to a standalone server it sends none)."""
    root: Path = tmp_path_factory.mktemp("secantus-rs")
    with secantus(root, standalone=False) as server:
        yield server


def test_write_concern_and_read_preference_are_honoured_on_the_wire(replica_set: MongoServer):
    """Every write carries the URL's write concern; the caller's reads carry its read
    preference; the write protocol's own reads (the header a commit is guarded by and a settle
    keeps, the journal, the owners) go to the primary whatever the URL says, since a lagging
    secondary would make a settle delete the generation just committed."""
    url = replica_set.url(fresh_database_name()) + "&w=majority&journal=true&readPreference=secondaryPreferred"
    wire = Wire()
    store = MongoStore(url, event_listeners=[wire], heartbeat=3600)
    secondary = {"mode": "secondaryPreferred"}
    try:
        wire.reset()
        store.put_memory(parse_memory(memory_doc("wired")), {})
        store.put_memory(parse_memory(memory_doc("wired")), {}, replace=True)
        store.recover(full=True)
        sent = wire.reset()
        writes = [c for c in sent if c["command"] in ("insert", "update", "delete")]
        assert {c["command"] for c in writes} == {"insert", "update", "delete"}
        assert all(c["writeConcern"] == {"w": "majority", "j": True} for c in writes)
        protocol_reads = [c for c in sent if c["command"] in ("find", "aggregate")]
        assert protocol_reads and all("$readPreference" not in c for c in protocol_reads), "primary"

        assert store.revision("wired") is not None
        assert store.items("wired", "events") and store.list_headers(MemoryFilter())[1] == 1
        assert store.consistent("wired", lambda: store.items("wired", "objects"))
        PoseService(store, "wired").pose("r_gripper", 5.0)
        reads = wire.reset()
        assert {c["find"] for c in reads if c["command"] == "find"} >= {"memories", "items_events", "buckets"}
        assert all(c.get("$readPreference") == secondary for c in reads), [c["command"] for c in reads]
    finally:
        store._client.drop_database(store._db.name)
        store.close()
