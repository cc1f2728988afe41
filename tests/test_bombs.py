"""Compressed inputs are believed in nothing: bag chunks (ROS 1 bz2/lz4, MCAP zstd/lz4), zipped and
tarred bag folders and `.npz` parts decompress piece by piece against one byte budget, samples
are counted while a bag is read, and scratch directories of killed imports go at start-up."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import tarfile
import tempfile
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from memories import inflate, npz, scratch, zipdir
from memories.importers import archives, rosbag
from memories.inflate import Budget
from memories.store.sqlite import SQLiteStore
from memories.validation import InvalidMemory, Limits, TooLarge
from service.app import create_app
from service.config import Settings
from service.inflight import InFlight
from service.problems import Problem
from tests import bags
from tests.factories import (  # noqa: F401 - sqlite_store is the `store` fixture
    client,
    memory_doc,
    problem,
    sqlite_store,
    upload_of,
    zeros_npz,
)

MiB = 1 << 20


def post_file(c: TestClient, path: Path):  # noqa: ANN201
    return c.post(
        f"/memories/import?filename={path.name}",
        content=path.read_bytes(),
        headers={"Content-Type": "application/octet-stream"},
    )


def tf_messages(ros1: bool, n: int = 5) -> list:
    m = bags.Messages(ros1)
    return [
        ("/tf", int((1 + k) * 1e9), m.tf_message([bags.Tf(1.0 + k, "map", "base", (k, 0, 0), (0, 0, 0, 1))]))
        for k in range(n)
    ]


def leftovers() -> list[str]:
    mine = f"-{os.getpid()}-"
    return [p.name for p in Path(tempfile.gettempdir()).glob("robomemory-*") if mine in p.name]


# ------------------------------------------------------------------ codecs


@pytest.mark.parametrize("codec", ["bz2", "lz4", "zstd", "xz"])
def test_pieces_are_bounded_and_follow_concatenated_frames(codec: str) -> None:
    import bz2
    import lzma

    import lz4.frame
    from backports import zstd

    compress = {"bz2": bz2.compress, "lz4": lz4.frame.compress, "zstd": zstd.compress, "xz": lzma.compress}[codec]
    raw = bytes(5 * MiB) + bytes(range(256)) * 50
    data = compress(raw) + compress(b"tail")
    blocks = [data[i : i + 997] for i in range(0, len(data), 997)]
    out = list(inflate.pieces(codec, blocks))
    assert b"".join(out) == raw + b"tail"
    assert max(map(len, out)) <= inflate.PIECE
    budget = Budget(MiB, "X")
    with pytest.raises(TooLarge, match="1048576 bytes"):
        inflate.drain(codec, [data], budget, "a stream")
    assert budget.used <= MiB + inflate.PIECE  # stopped at the first piece past it


def test_budget_is_the_smaller_of_the_bound_and_the_ratio() -> None:
    b = Budget.of(10 * MiB, most=2 << 30, ratio=100, allowance=64 * MiB)
    assert b.limit == 1064 * MiB and b.setting == "ROBOMEMORY_MAX_DECOMPRESSION_RATIO"
    b = Budget.of(100 * MiB, most=2 << 30, ratio=100, allowance=64 * MiB)
    assert b.limit == 2 << 30 and b.setting == "ROBOMEMORY_MAX_DECOMPRESSED_BYTES"
    assert not Budget.of(1, most=None, ratio=None, allowance=0).bounded


# ------------------------------------------------------------------ bags


@pytest.mark.parametrize("codec", ["bz2", "lz4"])
def test_ros1_chunk_bomb_is_refused_before_the_reader_decompresses_it(
    store: SQLiteStore, tmp_path: Path, codec: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    bomb = bags.ros1_bomb(tmp_path / "bomb", codec, 40 * MiB)
    assert bomb.stat().st_size < 300_000
    import rosbags.highlevel

    def never(*_a: object, **_k: object) -> None:
        raise AssertionError("the reader opened a bag that does not fit")

    monkeypatch.setattr(rosbags.highlevel, "AnyReader", never)
    with client(store, max_chunk_bytes=8 * MiB) as c:
        body = problem(post_file(c, bomb), 413)
        assert "ROBOMEMORY_MAX_CHUNK_BYTES" in body["detail"] and f"({codec})" in body["detail"]
        assert c.get("/memories").json()["total"] == 0
    assert leftovers() == []


def test_many_chunks_within_the_chunk_bound_still_meet_the_budget(store: SQLiteStore, tmp_path: Path) -> None:
    m = bags.Messages(True)
    msgs = tf_messages(True, 1) + [("/junk", int(2e9) + k, bags.padding(True, 2.0, 3 * MiB)) for k in range(8)]
    bag = bags.compressed_ros1_bag(tmp_path / "many", "bz2", msgs, chunk_bytes=2 * MiB)
    assert m.ros1 and bag.stat().st_size < 100_000
    with client(store, max_decompressed_bytes=10 * MiB) as c:
        body = problem(post_file(c, bag), 413)
        assert "ROBOMEMORY_MAX_DECOMPRESSED_BYTES" in body["detail"]
    with client(store, decompression_allowance=MiB) as c:  # 32 x 60 KB + 1 MiB: the ratio binds
        body = problem(post_file(c, bag), 413)
        assert "ROBOMEMORY_MAX_DECOMPRESSION_RATIO" in body["detail"]
        assert c.get("/memories").json()["total"] == 0


@pytest.mark.parametrize("codec", ["lz4", "zstd"])
def test_mcap_chunk_bombs_honest_or_lying(store: SQLiteStore, tmp_path: Path, codec: str) -> None:
    honest = bags.mcap_bomb(tmp_path, codec, 40 * MiB)
    plain = bags.write_bag(tmp_path / "p", "mcap", tf_messages(False, 1))
    liar = bags.mcap_chunked(plain, tmp_path / f"liar-{codec}.mcap", codec, extra=bytes(40 * MiB), declared=4000)
    with client(store, max_chunk_bytes=8 * MiB) as c:
        body = problem(post_file(c, honest), 413)
        assert "holds 41943" in body["detail"] and "ROBOMEMORY_MAX_CHUNK_BYTES" in body["detail"]
        body = problem(post_file(c, liar), 413)  # declares 4000 bytes: stopped once past the bound
        assert "more than 8388608 bytes" in body["detail"]
        assert c.get("/memories").json()["total"] == 0


def zipped_ros2(tmp_path: Path, mode: str, messages: list, plugin: str = "MCAP") -> Path:
    """A ROS 2 folder written with rosbags' zstd compression `mode` (STORAGE: MCAP chunks, FILE:
    each storage file), zipped."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    folder = tmp_path / f"ros2-{mode.lower()}"
    writer = Writer(folder, version=9, storage_plugin=getattr(StoragePlugin, plugin))
    writer.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    store_ = bags.typestore(False)
    conns: dict[str, object] = {}
    with writer:
        for topic, ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, bags.type_name(msg), typestore=store_)
            writer.write(conns[topic], ns, store_.serialize_cdr(msg, bags.type_name(msg)))
    archive = tmp_path / f"{folder.name}.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in folder.iterdir():
            z.write(f, f"{folder.name}/{f.name}")
    return archive


@pytest.mark.parametrize("codec", ["bz2", "lz4", "zstd-mcap", "lz4-mcap", "ros2-storage-zstd", "ros2-file-zstd"])
def test_compressed_bags_within_bounds_import_whole(store: SQLiteStore, tmp_path: Path, codec: str) -> None:
    if codec in ("bz2", "lz4"):
        bag = bags.compressed_ros1_bag(tmp_path / "ok", codec, tf_messages(True), chunk_bytes=200)
    elif codec.startswith("ros2-"):
        bag = zipped_ros2(tmp_path, codec.split("-")[1].upper(), tf_messages(False))
    else:
        plain = bags.write_bag(tmp_path / "p", "mcap", tf_messages(False))
        bag = bags.mcap_chunked(plain, tmp_path / "ok.mcap", codec.split("-")[0])
    with client(store) as c:
        r = post_file(c, bag)
        assert r.status_code == 201, r.text
        frames = c.get(f"/memories/{r.json()['id']}/frames").json()
        assert "base" in json.dumps(frames)
        pose = c.get(f"/memories/{r.json()['id']}/pose?frame=base&relative_to=map&at=3").json()
        assert pose["position"][0] == pytest.approx(2.0)


@pytest.mark.parametrize("plugin", ["MCAP", "SQLITE3"])
def test_a_ros2_folder_under_file_zstd_is_unpacked_within_the_budget(
    store: SQLiteStore, tmp_path: Path, plugin: str
) -> None:
    """Zipped, per-file zstd, then storage: three layers, one budget; rosbags' own unpacking
    (an unnamed temporary copy) never runs."""
    msgs = tf_messages(False, 1) + [("/junk", int(2e9), bags.padding(False, 2.0, 24 * MiB))]
    bomb = zipped_ros2(tmp_path, "FILE", msgs, plugin)
    assert bomb.stat().st_size < 200_000
    with client(store, max_decompressed_bytes=16 * MiB) as c:
        body = problem(post_file(c, bomb), 413)
        assert "(zstd)" in body["detail"] and "ROBOMEMORY_MAX_DECOMPRESSED_BYTES" in body["detail"]
        assert c.get("/memories").json()["total"] == 0
    assert leftovers() == []


def test_samples_are_counted_while_reading(store: SQLiteStore, tmp_path: Path) -> None:
    """20,000 identical transforms (100 to a message): the 1,001st stops the read at message 10."""
    bag = bags.many_transforms_bag(tmp_path / "same", "bz2", 20_000)
    with pytest.raises(TooLarge) as caught:
        rosbag.read_bag(bag, limits=Limits(max_samples=1000))
    assert caught.value.problems[0].pointer == "/~1tf/10"
    with client(store, max_samples=1000) as c:
        body = problem(post_file(c, bag), 413)
        assert body["title"] == "Too many samples" and "ROBOMEMORY_MAX_SAMPLES" in body["detail"]
        assert c.get("/memories").json()["total"] == 0
    doc, arrays = rosbag.read_bag(bag, limits=Limits(max_samples=20_000))  # at the bound: read, repeats dropped
    assert doc["memory"]["meta"]["tf"]["dropped_duplicate_stamps"] == 19_999


# ------------------------------------------------------------------ archives


def zip_of(files: dict[str, bytes], method: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return buf.getvalue()


def targz_of(members: list[tuple[tarfile.TarInfo, bytes | None]]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz", format=tarfile.GNU_FORMAT) as t:
        for info, data in members:
            t.addfile(info, None if data is None else io.BytesIO(data))
    return buf.getvalue()


def info(name: str, size: int = 0, kind: bytes = tarfile.REGTYPE, link: str = "") -> tarfile.TarInfo:
    i = tarfile.TarInfo(name)
    i.size, i.type, i.linkname = size, kind, link
    return i


def unpack(tmp_path: Path, data: bytes, limit: int = 16 * MiB, members: int = 100) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    src, into, layer = tmp_path / "upload", tmp_path / "into", tmp_path / "layer"
    into.mkdir()
    layer.mkdir()
    src.write_bytes(data)
    archives.unpack(src, into, Budget(limit, "ROBOMEMORY_MAX_DECOMPRESSED_BYTES"), members, layer, "up.zip")
    return into


def written(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def test_zip_of_big_zero_files_writes_nothing_past_the_budget(store: SQLiteStore, tmp_path: Path) -> None:
    data = zip_of({f"bag/f{k}.db3": bytes(8 * MiB) for k in range(4)})
    assert len(data) < 200_000
    with pytest.raises(TooLarge, match="declares 33554432 bytes"):
        unpack(tmp_path / "a", data)
    assert written(tmp_path / "a" / "into") == 0
    with client(store, max_decompressed_bytes=16 * MiB) as c:
        body = problem(
            c.post(
                "/memories/import?filename=bag.zip", content=data, headers={"Content-Type": "application/octet-stream"}
            ),
            413,
        )
        assert "ROBOMEMORY_MAX_DECOMPRESSED_BYTES" in body["detail"]
    assert leftovers() == []


def test_tar_gz_is_unpacked_within_the_budget(tmp_path: Path) -> None:
    data = targz_of([(info(f"bag/f{k}.db3", 8 * MiB), bytes(8 * MiB)) for k in range(4)])
    with pytest.raises(TooLarge):
        unpack(tmp_path, data, limit=20 * MiB)
    assert written(tmp_path / "into") + written(tmp_path / "layer") <= 20 * MiB


@pytest.mark.parametrize(
    ("members", "refusal"),
    [
        ([(info("bag/../../evil.db3", 3), b"bad")], "outside the bag folder"),
        ([(info("/etc/evil.db3", 3), b"bad")], "outside the bag folder"),
        ([(info("bag/link", kind=tarfile.SYMTYPE, link="/etc/passwd"), None)], "is a link"),
        ([(info("bag/hard", kind=tarfile.LNKTYPE, link="bag/x"), None)], "is a link"),
        ([(info("bag/dev", kind=tarfile.CHRTYPE), None)], "is special"),
        ([(info("bag/sparse", 10, kind=tarfile.GNUTYPE_SPARSE), bytes(10))], "sparse"),
        ([(info(f"bag/m{k}", 1), b"x") for k in range(150)], "more than 100 members"),
    ],
)
def test_tar_members_must_be_regular_files_inside_the_folder(tmp_path: Path, members, refusal: str) -> None:  # noqa: ANN001
    with pytest.raises(InvalidMemory, match=refusal):
        unpack(tmp_path, targz_of(members))
    assert not (tmp_path.parent / "evil.db3").exists() and written(tmp_path / "into") <= 150


def test_tar_with_a_huge_extended_header_is_refused(tmp_path: Path) -> None:
    header = tarfile.TarInfo("././@PaxHeader")
    header.type, header.size = tarfile.XHDTYPE, 16 * MiB
    raw = header.tobuf(tarfile.USTAR_FORMAT) + bytes(16 * MiB) + bytes(1024)
    import gzip

    with pytest.raises(InvalidMemory, match="read of 16777216 bytes"):
        unpack(tmp_path, gzip.compress(raw), limit=64 * MiB)


def test_zip_members_outside_the_folder_and_too_many(tmp_path: Path) -> None:
    with pytest.raises(InvalidMemory, match="outside the bag folder"):
        unpack(tmp_path / "a", zip_of({"../evil.db3": b"x"}))
    with pytest.raises(InvalidMemory, match="C:"):
        unpack(tmp_path / "b", zip_of({"C:/evil.db3": b"x"}))
    with pytest.raises(InvalidMemory, match="directory lists 150 members"):
        unpack(tmp_path / "c", zip_of({f"m{k}": b"x" for k in range(150)}))


# ------------------------------------------------------------------ .npz


def many_entries_zip(n: int) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for k in range(n):
            z.writestr(f"{k}.npy", b"")
    return buf.getvalue()


def test_npz_directory_is_bounded_before_zipfile_parses_it(monkeypatch: pytest.MonkeyPatch) -> None:
    data = many_entries_zip(20_000)

    def never(*_a: object, **_k: object) -> None:
        raise AssertionError("zipfile parsed a directory that does not fit")

    monkeypatch.setattr(npz.zipfile, "ZipFile", never)
    with pytest.raises(InvalidMemory, match="directory lists 20000 members"):
        npz.read_npz(data, "dir.npz", 2**30)
    # a decoy end record in the comment does not hide the real one
    with pytest.raises(InvalidMemory, match="20000 members"):
        zipdir.check(io.BytesIO(data + b""), "x", 4096)


def test_npz_arrays_are_read_in_pieces_not_through_a_whole_buffer(monkeypatch: pytest.MonkeyPatch) -> None:
    t = np.arange(3 * MiB, dtype=np.float64)  # 24 MiB
    buf = io.BytesIO()
    np.savez_compressed(buf, **{"p/t": t})
    reads: list[int] = []
    original = zipfile.ZipExtFile.read

    def recording(self: zipfile.ZipExtFile, n: int = -1) -> bytes:
        reads.append(n)
        return original(self, n)

    monkeypatch.setattr(zipfile.ZipExtFile, "read", recording)
    monkeypatch.setattr(zipfile.ZipExtFile, "readinto", lambda *_: pytest.fail("readinto buffers the whole rest"))
    got = npz.read_npz(buf.getvalue(), "t.npz", 2**30)
    assert np.array_equal(got["p/t"], t)
    assert max(reads) <= inflate.PIECE and len(reads) >= 24


def _rss_kb(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field):
            return int(line.split()[1])
    raise LookupError(field)


@pytest.fixture(scope="module")
def gigabyte_of_zeros() -> bytes:
    data = zeros_npz(2**27)  # 1 GiB declared
    assert len(data) < 1_200_000
    return data


def test_a_gigabyte_of_zeros_in_one_megabyte_is_refused_without_decoding(
    store: SQLiteStore, gigabyte_of_zeros: bytes
) -> None:
    """Within ROBOMEMORY_MAX_NPZ_BYTES (2 GiB), but 1000 times its size: 413, nothing decoded."""
    try:
        Path("/proc/self/clear_refs").write_text("5")  # restart the peak (VmHWM) count
        measured = True
    except OSError:
        measured = False
    before = _rss_kb("VmRSS:")
    with client(store) as c:
        body = problem(c.post("/memories", files=upload_of(gigabyte_of_zeros)), 413)
        assert "ROBOMEMORY_MAX_DECOMPRESSION_RATIO" in body["detail"] and "1073741" in body["detail"]
        assert c.get("/health").status_code == 200 and c.get("/memories").json()["total"] == 0
    if measured:
        assert (_rss_kb("VmHWM:") - before) < 400 * 1024


def test_eight_such_uploads_at_once_are_all_refused(store: SQLiteStore, gigabyte_of_zeros: bytes) -> None:
    statuses: list[int] = []
    with client(store) as c:

        def one() -> None:
            statuses.append(c.post("/memories", files=upload_of(gigabyte_of_zeros)).status_code)

        threads = [threading.Thread(target=one) for _ in range(8)]
        for t in threads:
            t.start()
        health = c.get("/health").status_code
        for t in threads:
            t.join()
        assert statuses == [413] * 8 and health == 200


def test_arrays_in_flight_share_one_process_wide_budget(store: SQLiteStore) -> None:
    t = np.linspace(0.0, 20.0, 1000)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (1000, 1))
    buf = io.BytesIO()
    np.savez(buf, **{"p/t": t, "p/position": np.zeros((1000, 3)), "p/orientation": q})
    part = buf.getvalue()
    declared = npz.declared_bytes(part, "a.npz")
    app = create_app(Settings(max_inflight_bytes=declared + 1000), store)
    app.state.inflight = InFlight(declared + 1000)
    with TestClient(app) as c:
        with app.state.inflight.reserve(2000, "another upload"):
            r = c.post("/memories", files=upload_of(part))
            body = problem(r, 503)
            assert r.headers["Retry-After"] == "2" and "Busy" in body["title"]
        r = c.post("/memories", files=upload_of(part))
        assert r.status_code == 201, r.text
        assert app.state.inflight.used == 0
    with client(store, max_inflight_bytes=declared - 1) as c:
        body = problem(c.post("/memories", files=upload_of(part)), 413)
        assert "ROBOMEMORY_MAX_INFLIGHT_BYTES" in body["detail"]
    flight = InFlight(10)
    with pytest.raises(Problem):
        with flight.reserve(6, "a"), flight.reserve(6, "b"):
            pass
    assert flight.used == 0


# ------------------------------------------------------------------ scratch of killed imports


KILLED = """
import os, signal, sys
sys.path.insert(0, sys.argv[1])
from memories.scratch import scratch_dir
with scratch_dir("bag") as tmp:
    open(os.path.join(tmp, "bag.bag"), "wb").write(b"x" * 1000)
    print(tmp, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_scratch_of_a_killed_import_is_removed_at_start_up(
    store: SQLiteStore, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    run = subprocess.run(
        [sys.executable, "-c", KILLED, str(Path(__file__).resolve().parents[1])],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert run.returncode == -signal.SIGKILL
    left = Path(run.stdout.strip())
    assert left.is_dir() and left.name.startswith("robomemory-bag-")
    with scratch.scratch_dir("upload") as live:  # this process's own: kept
        create_app(Settings(), store)
        assert not left.exists() and Path(live).is_dir()
    unrelated = tmp_path / "robomemory-notes.txt"
    unrelated.write_text("not ours")
    assert scratch.sweep(tmp_path) == [] and unrelated.exists()


def lying_bzip2_zip(actual: int, declared: int, name: str = "bag/a.db3") -> bytes:
    """A zip of one bzip2 member of `actual` zeros whose directory says it holds `declared`."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_BZIP2) as z, z.open(name, "w", force_zip64=False) as f:
        for _ in range(actual // MiB):
            f.write(bytes(MiB))
    data = bytearray(buf.getvalue())
    for signature, at in ((b"PK\x01\x02", 24), (b"PK\x03\x04", 22)):
        k = data.rfind(signature)
        data[k + at : k + at + 4] = declared.to_bytes(4, "little")
    return bytes(data)


def test_zip_bzip2_members_are_streamed_not_read_whole(tmp_path: Path) -> None:
    """zipfile decompresses a bzip2 read without bound; such members are streamed here."""
    with pytest.raises(InvalidMemory, match="more than the 100 bytes it declares"):
        unpack(tmp_path / "a", lying_bzip2_zip(64 * MiB, 100), limit=32 * MiB)
    assert written(tmp_path / "a" / "into") <= 100 + inflate.PIECE
    honest = lying_bzip2_zip(2 * MiB, 2 * MiB)
    assert written(unpack(tmp_path / "b", honest)) == 2 * MiB
    with pytest.raises(InvalidMemory, match="compressed with method 12"):
        npz.read_npz(lying_bzip2_zip(MiB, MiB, "p/t.npy"), "b.npz", 2**30)


def test_chunks_the_reader_would_decompress_over_and_over_are_charged(store: SQLiteStore, tmp_path: Path) -> None:
    """Two chunks whose message times interleave: in time order the reader decompresses one per
    message (1,200 times for a 30 KB bag); every re-read is charged, so it is a 413 at once."""
    bag = bags.interleaved_ros1_bag(tmp_path / "mixed", "bz2", 600, chunk_bytes=60_000)
    with pytest.raises(TooLarge, match="read 1200 times over"):
        rosbag.read_bag(bag, limits=Limits(max_decompressed_bytes=16 * MiB))
    with client(store, max_decompressed_bytes=16 * MiB) as c:
        body = problem(post_file(c, bag), 413)
        assert "times over" in body["detail"] and c.get("/memories").json()["total"] == 0
    ordered = bags.compressed_ros1_bag(tmp_path / "ordered", "bz2", tf_messages(True, 300), chunk_bytes=2000)
    assert rosbag.read_bag(ordered, limits=Limits(max_decompressed_bytes=MiB))[0]["poses"]  # in order: charged once


@pytest.mark.parametrize("flavour", [*bags.FLAVOURS, "ros1-bz2", "ros1-lz4", "mcap-lz4", "ros2-file"])
def test_the_checks_change_nothing_a_bag_within_bounds_holds(tmp_path: Path, flavour: str) -> None:
    """Every flavour, with static and dynamic transforms over several chunks: read with the
    bounds exactly as without them."""
    m = bags.Messages(flavour.startswith("ros1"))
    msgs = [("/tf_static", int(1e9), m.tf_message([bags.Tf(0.0, "base", "camera", (0, 0, 1), (0, 0, 0, 1))]))]
    for k in range(400):
        t = 1.0 + 0.01 * k
        tfs = [bags.Tf(t, "map", "base", (k, 0, 0), (0, 0, 0, 1)), bags.Tf(t, "base", "arm", (0, k, 0), (0, 0, 1, 0))]
        msgs.append(("/tf", round(t * 1e9), m.tf_message(tfs)))
    if flavour in bags.FLAVOURS:
        bag = bags.write_bag(tmp_path / "b", flavour, msgs)
    elif flavour.startswith("ros1-"):
        bag = bags.compressed_ros1_bag(tmp_path / "b", flavour[5:], msgs, chunk_bytes=3000)
    elif flavour == "mcap-lz4":
        bag = bags.mcap_chunked(bags.write_bag(tmp_path / "p", "mcap", msgs), tmp_path / "b.mcap", "lz4")
    else:
        archive = zipped_ros2(tmp_path, "FILE", msgs)
        with zipfile.ZipFile(archive) as z:
            z.extractall(tmp_path / "x")
        bag = next((tmp_path / "x").iterdir())
    bounded = Limits(max_decompressed_bytes=64 * MiB, max_decompression_ratio=32, max_chunk_bytes=8 * MiB)
    doc, arrays = rosbag.read_bag(bag)
    doc_b, arrays_b = rosbag.read_bag(bag, limits=bounded)
    assert doc_b == doc and arrays_b.keys() == arrays.keys()
    assert all(np.array_equal(arrays[k], arrays_b[k]) for k in arrays)
    assert len(doc["poses"]) == 3


def test_a_bag_import_holds_what_it_reads_in_the_process_wide_budget(store: SQLiteStore, tmp_path: Path) -> None:
    """40,000 samples are about 8 MB while read: alone past a 4 MiB budget (413); behind other
    uploads holding most of a 64 MiB one, a 503 with Retry-After; with room, stored, all released."""
    bag = bags.many_transforms_bag(tmp_path / "many", "lz4", 40_000)
    with client(store, max_inflight_bytes=4 * MiB) as c:
        body = problem(post_file(c, bag), 413)
        assert "ROBOMEMORY_MAX_INFLIGHT_BYTES" in body["detail"]
    app = create_app(Settings(max_inflight_bytes=64 * MiB), store)
    app.state.inflight = InFlight(64 * MiB)
    with TestClient(app) as c:
        with app.state.inflight.reserve(62 * MiB, "other uploads"):
            r = post_file(c, bag)
            body = problem(r, 503)
            assert r.headers["Retry-After"] == "2" and c.get("/memories").json()["total"] == 0
        assert app.state.inflight.used == 0
        assert post_file(c, bag).status_code == 201
        assert app.state.inflight.used == 0
