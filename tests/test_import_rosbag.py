"""ROS bag import: every flavour, tf2's hard cases against an independent scipy computation, extra
pose topics, corrupt bags refused whole, content ids across transports."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from memories.store.sqlite import SQLiteStore
from service.app import create_app
from service.cli import app as cli
from service.config import Settings
from tests.bags import FLAVOURS, Messages, Tf, tf_bag, write_bag
from tests.tf_reference import reference_pose, same_rotation

T0 = 1_700_000_000.0
NS = 1_000_000_000
runner = CliRunner()


def q_of(rz: float, rx: float = 0.0) -> np.ndarray:
    return Rotation.from_euler("zx", [rz, rx]).as_quat()


def scene() -> tuple[list[tuple[int, list[Tf]]], list[tuple[int, list[Tf]]]]:
    """Dynamic and static tf messages `(record_ns, transforms)`, in record order, with the hard
    cases: stamps out of order, a duplicate stamp, a re-parented cup, a static-then-dynamic camera."""
    dynamic: list[tuple[int, list[Tf]]] = []
    for k in range(50):  # base in map, 10 Hz; each pair of messages arrives swapped
        t = T0 + k * 0.1
        dynamic.append((0, [Tf(t, "map", "base", (0.1 * k, 0.02 * k * k % 1.0, 0.0), q_of(0.05 * k))]))
    for k in range(0, 49, 2):
        dynamic[k], dynamic[k + 1] = dynamic[k + 1], dynamic[k]
    for k in range(35):  # the arm in base at 7 Hz
        t = T0 + 0.05 + k / 7.0
        dynamic.append((0, [Tf(t, "base", "arm", (0.3, 0.1 * np.sin(k), 0.5), q_of(0.1 * k, 0.2))]))
    for k in range(50):  # the cup: on the table (map), carried (arm), put back (map)
        t = T0 + 0.02 + k * 0.1
        parent = "arm" if 20 <= k < 35 else "map"
        xyz = (0.0, 0.0, 0.1) if parent == "arm" else (1.0 + 0.01 * k, 0.5, 0.8)
        dynamic.append((0, [Tf(t, parent, "cup", xyz, q_of(0.02 * k))]))
    dynamic.append((0, [Tf(T0 + 1.0, "map", "base", (9.0, 9.0, 9.0), q_of(1.0))]))  # duplicate stamp: ignored
    for k in range(10):  # the camera: static first, then driven by a pan unit
        t = T0 + 2.5 + k * 0.2
        dynamic.append((0, [Tf(t, "base", "camera", (0.0, 0.0, 1.2), q_of(0.3 * k))]))
    static = [
        (
            0,
            [
                Tf(0.0, "base", "laser", (0.2, 0.0, 0.3), q_of(0.0)),
                Tf(T0 + 1.0, "base", "camera", (0.0, 0.0, 1.1), q_of(-0.5)),
            ],
        ),
    ]
    # record times: arrival order, 5 ms apart, starting a little after the first stamp
    dynamic = [(int((T0 + 0.01) * NS) + i * 5_000_000, tfs) for i, (_, tfs) in enumerate(dynamic)]
    static = [(int(T0 * NS) + 1_000_000, tfs) for _, tfs in static]
    return dynamic, static


def reference(dynamic, static) -> dict[str, list]:
    """child -> samples as the documented conventions say, built with plain Python."""
    stamps = [x.t for _, tfs in dynamic for x in tfs]
    start = min(min(stamps), min(ns for ns, _ in dynamic) / NS)
    arrivals: dict[str, list] = {}
    order = 0
    for source, msgs in (("dynamic", dynamic), ("static", static)):
        for _, tfs in msgs:
            for x in tfs:
                t = max(x.t, start) if source == "static" else x.t
                arrivals.setdefault(x.child, []).append(
                    [t, x.parent, np.array(x.xyz, float), np.array(x.q), source, order]
                )
                order += 1
    raw = {}
    for child, rows in arrivals.items():
        statics = [r for r in rows if r[4] == "static"]
        if statics:
            min(statics, key=lambda r: r[0])[0] = start
        rows.sort(key=lambda r: (r[0], r[5] if r[4] == "dynamic" else -r[5]))
        kept = [r for k, r in enumerate(rows) if k == 0 or r[0] != rows[k - 1][0]]
        raw[child] = [tuple(r[:5]) for r in kept]
    return raw


@pytest.fixture()
def client(tmp_path):
    with TestClient(create_app(Settings(), SQLiteStore(tmp_path / "store"))) as c:
        yield c


def upload(client: TestClient, bag: Path, **params):
    """A single-file bag as the raw body; a ROS 2 folder as multipart parts."""
    query = "&".join(f"{k}={v}" for k, v in params.items())
    url = f"/memories/import?format=rosbag&{query}"
    if bag.is_file():
        raw = {"Content-Type": "application/octet-stream"}
        return client.post(f"{url}&filename={bag.name}", headers=raw, content=bag.read_bytes())
    parts = [("files", (p.name, p.read_bytes(), "application/octet-stream")) for p in sorted(bag.iterdir())]
    return client.post(url, files=parts)


def check_poses(client, mid: str, raw: dict, frames, span, seed: int, n: int = 12) -> None:
    rng = np.random.default_rng(seed)
    for mode in ("linear", "step"):
        for t in rng.uniform(*span, n):
            for frame, target in frames:
                r = client.get(
                    f"/memories/{mid}/pose",
                    params={"frame": frame, "at": float(t), "relative_to": target, "interpolation": mode},
                )
                try:
                    p, rot = reference_pose(raw, frame, target, float(t), mode)
                except LookupError:  # before a frame's first sample: refused, as tf2 refuses
                    assert r.status_code == 404 and r.json()["title"] == "Pose unknown", r.text
                    continue
                assert r.status_code == 200, (frame, target, t, r.text)
                ans = r.json()
                assert np.allclose(ans["position"], p, atol=1e-9), (frame, target, t, mode)
                assert same_rotation(np.array(ans["orientation"]), rot), (frame, target, t, mode)


FRAMES = [("cup", "map"), ("cup", "base"), ("arm", "map"), ("camera", "map"), ("laser", "cup"), ("base", "map")]


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_each_flavour_imports_and_its_poses_equal_scipy(client, tmp_path, flavour):
    dynamic, static = scene()
    bag = tf_bag(tmp_path / "demo", flavour, dynamic, static)
    r = upload(client, bag)
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    head = client.get(f"/memories/{mid}").json()
    assert head["name"] == "demo"
    bag_meta = head["meta"]["bag"]
    assert bag_meta["storage"] == {"ros1": "rosbag1", "ros2-db3": "rosbag2-sqlite3"}.get(flavour, "rosbag2-mcap")
    assert {t["topic"]: t["messages"] for t in bag_meta["topics"]} == {"/tf": len(dynamic), "/tf_static": 1}
    assert bag_meta["start"] == pytest.approx(dynamic[0][0] / 1e9 - 0.009, abs=0.01)
    assert head["start"] == pytest.approx(T0) and head["end"] == pytest.approx(dynamic[-1][0] / 1e9)
    raw = reference(dynamic, static)
    tree = {f["frame"]: f for f in client.get(f"/memories/{mid}/frames").json()["frames"]}
    assert [p["parent"] for p in tree["cup"]["parents"]] == ["map", "arm", "map"]
    assert tree["laser"]["static"] and tree["laser"]["start"] == pytest.approx(head["start"])
    assert tree["base"]["samples"] == 50  # the duplicate stamp was dropped
    assert head["meta"]["tf"]["dropped_duplicate_stamps"] == 1
    check_poses(client, mid, raw, FRAMES, (head["start"], head["end"] + 0.5), seed=len(flavour))
    # the camera holds its static value until its first dynamic sample, never interpolated across
    r = client.get(f"/memories/{mid}/pose", params={"frame": "camera", "at": T0 + 2.4, "relative_to": "base"})
    assert r.json()["position"] == pytest.approx([0.0, 0.0, 1.1])
    assert client.post("/memories/import?format=rosbag", content=b"").status_code == 400


def test_same_bag_twice_is_409_over_raw_body_multipart_zip_and_cli(client, tmp_path):
    dynamic, static = scene()
    folder = tf_bag(tmp_path / "run7", "ros2-mcap", dynamic, static)
    first = upload(client, folder)
    assert first.status_code == 201, first.text
    mid = first.json()["id"]
    zipped = io.BytesIO()
    with zipfile.ZipFile(zipped, "w") as z:
        for p in folder.iterdir():
            z.write(p, f"renamed/{p.name}")
    again = client.post(
        "/memories/import", headers={"Content-Type": "application/octet-stream"}, content=zipped.getvalue()
    )  # no format: sniffed
    assert again.status_code == 409, again.text
    assert mid in again.json()["detail"]
    single = tf_bag(tmp_path / "one", "ros1", dynamic, static)
    r = client.post(
        "/memories/import?filename=whatever.bin",
        headers={"Content-Type": "application/octet-stream"},
        content=single.read_bytes(),
    )
    assert r.status_code == 201
    r2 = client.post("/memories/import", files={"bag": ("other-name.bag", single.read_bytes())})
    assert r2.status_code == 409
    store = client.app.state.store
    assert store.memory_ids() == sorted([mid, r.json()["id"]]) or set(store.memory_ids()) == {mid, r.json()["id"]}


def test_cli_load_twice_names_the_id_and_replace(tmp_path):
    dynamic, static = scene()
    bag = tf_bag(tmp_path / "drive", "ros1", dynamic, static)
    folder = tf_bag(tmp_path / "drive2", "ros2-db3", dynamic, static)
    store = str(tmp_path / "s")
    first = runner.invoke(cli, ["load", str(bag), str(folder), "--store", store, "--json"])
    assert first.exit_code == 0, first.output
    stored = json.loads(first.stdout)
    assert [r["status"] for r in stored] == ["stored", "stored"]
    again = runner.invoke(cli, ["load", str(bag), "--store", store])
    assert again.exit_code == 1
    assert f"already stored as {stored[0]['id']}; use --replace" in again.output
    assert runner.invoke(cli, ["load", str(folder), "--store", store, "--replace"]).exit_code == 0
    listing = json.loads(runner.invoke(cli, ["list", "--store", store, "--json"]).stdout)
    assert {i["name"] for i in listing["items"]} == {"drive", "drive2"}
    checked = runner.invoke(cli, ["validate", str(bag), "--json"])
    samples = sum(len(x) for x in reference(dynamic, static).values())
    assert json.loads(checked.stdout)["counts"]["pose_samples"] == samples


def test_extra_topics_become_frames_and_unknown_topics_are_named(client, tmp_path):
    m = Messages(ros1=False)
    msgs = []
    for k in range(20):
        t = T0 + 0.1 * k
        ns = int(t * NS)
        msgs.append(("/tf", ns, m.tf_message([Tf(t, "map", "odom", (0.0, 0.0, 0.0), (0, 0, 0, 1))])))
        msgs.append(("/odom", ns, m.odometry(t, "odom", "base_footprint", (0.1 * k, 0.0, 0.0), q_of(0.1 * k))))
        msgs.append(("/goal_pose", ns, m.pose_stamped(t, "map", (2.0, 1.0, 0.0), q_of(0.5))))
    bag = write_bag(tmp_path / "nav", "ros2-db3", msgs)
    r = upload(client, bag, topics="/odom,/goal_pose=goal")
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    frames = {f["frame"]: f for f in client.get(f"/memories/{mid}/frames").json()["frames"]}
    assert frames["base_footprint"]["parents"][0]["parent"] == "odom" and frames["goal"]["samples"] == 20
    at = {"frame": "base_footprint", "at": T0 + 1.05, "relative_to": "map"}
    pose = client.get(f"/memories/{mid}/pose", params=at)
    assert pose.json()["position"] == pytest.approx([1.05, 0.0, 0.0])
    goal = client.get(f"/memories/{mid}/pose", params={"frame": "goal", "at": T0 + 1.0, "relative_to": "odom"})
    assert goal.json()["position"] == pytest.approx([2.0, 1.0, 0.0])
    bad = upload(client, bag, topics="/odm", replace="true")
    assert bad.status_code == 422 and "did you mean /odom" in bad.json()["errors"][0]["detail"]
    clash = upload(client, bag, topics="/goal_pose=odom", replace="true")
    assert clash.status_code == 422 and "/goal_pose=NAME" in clash.json()["detail"]


def _corrupt(path: Path, at: float) -> bytes:
    """256 random bytes over the middle of the bag's (single) chunk."""
    data = bytearray(path.read_bytes())
    k = int(len(data) * at)
    data[k : k + 256] = np.random.default_rng(3).bytes(256)
    return bytes(data)


@pytest.mark.parametrize("flavour", ["ros1", "mcap"])
def test_corrupt_chunk_is_422_and_stores_nothing(client, tmp_path, flavour):
    """ROS 1: a bz2 chunk fails to decompress. MCAP as rosbags writes it has no chunk CRC, so the
    garbage shows as records and CDR messages whose lengths run past their chunk."""
    dynamic, static = scene()
    m = Messages(flavour == "ros1")
    msgs = [("/tf", ns, m.tf_message(tfs)) for ns, tfs in dynamic]
    bag = write_bag(tmp_path / "broken", flavour, msgs, compress=True)
    r = client.post(
        "/memories/import?format=rosbag",
        headers={"Content-Type": "application/octet-stream"},
        content=_corrupt(bag, 0.5),
    )
    assert r.status_code == 422, r.text
    assert "cannot be read" in r.json()["detail"] and "nothing stored" in r.json()["detail"]
    assert r.headers["content-type"].startswith("application/problem+json")
    truncated = bag.read_bytes()[: len(bag.read_bytes()) * 2 // 3]
    assert (
        client.post(
            "/memories/import?format=rosbag", headers={"Content-Type": "application/octet-stream"}, content=truncated
        ).status_code
        == 422
    )
    assert client.get("/memories").json()["total"] == 0


def test_parts_nobody_understands_are_named(client, tmp_path):
    dynamic, static = scene()
    bag = tf_bag(tmp_path / "x", "ros1", dynamic, static)
    r = client.post(
        "/memories/import",
        files=[("a", ("x.bag", bag.read_bytes())), ("b", ("notes.html", b"<!doctype html><html></html>"))],
    )
    assert r.status_code == 422
    assert r.json()["errors"] == [{"pointer": "/notes.html", "detail": r.json()["errors"][0]["detail"]}]
    assert "HTML" in r.json()["errors"][0]["detail"]
    assert client.get("/memories").json()["total"] == 0


def test_ros1_tf_messages_and_a_foreign_tf_topic(client, tmp_path):
    """ROS 1 `tf/tfMessage` on /tf reads as tf2's message does; /tf carrying another type is a
    422 naming the topic and its type, not a corrupt bag."""
    m = Messages(ros1=True, legacy_tf=True)
    msgs = [
        ("/tf", int((T0 + k) * NS), m.tf_message([Tf(T0 + k, "/map", "/base", (k, 0, 0), (0, 0, 0, 1))]))
        for k in range(3)
    ]
    r = upload(client, write_bag(tmp_path / "old", "ros1", msgs))
    assert r.status_code == 201, r.text
    for frame, target in (("base", "map"), ("/base", "/map")):  # tf1 names are tf2 names with a `/`
        at = {"frame": frame, "at": T0 + 1.5, "relative_to": target}
        pose = client.get(f"/memories/{r.json()['id']}/pose", params=at)
        assert pose.json()["position"] == pytest.approx([1.5, 0.0, 0.0]), pose.text
    odd = [("/tf", int(T0 * NS), m.pose_stamped(T0, "map", (0, 0, 0), (0, 0, 0, 1)))]
    bad = upload(client, write_bag(tmp_path / "odd", "ros1", odd))
    assert bad.status_code == 422, bad.text
    (err,) = bad.json()["errors"]
    assert err["pointer"] == "/~1tf" and "geometry_msgs/msg/PoseStamped, not a tf message" in err["detail"]
    assert client.get("/memories").json()["total"] == 1


@pytest.mark.parametrize("flavour", ["ros2-db3", "ros2-mcap"])
def test_a_ros2_folder_and_its_storage_file_alone_are_one_recording(client, tmp_path, flavour):
    """The CLI loads the folder; its storage file sent alone as a raw body is the same memory (409),
    and so is the folder whatever its metadata.yaml says."""
    dynamic, static = scene()
    folder = tf_bag(tmp_path / "run", flavour, dynamic, static)
    store = client.app.state.store
    out = runner.invoke(cli, ["load", str(folder), "--store", str(tmp_path / "store"), "--json"])
    assert out.exit_code == 0, out.output
    (stored,) = json.loads(out.stdout)
    storage = next(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap"))
    r = client.post(
        "/memories/import", headers={"Content-Type": "application/octet-stream"}, content=storage.read_bytes()
    )
    assert r.status_code == 409, r.text
    assert stored["id"] in r.json()["detail"]
    (folder / "metadata.yaml").write_text((folder / "metadata.yaml").read_text() + "\n# reindexed\n")
    assert upload(client, folder).status_code == 409
    assert store.memory_ids() == [stored["id"]]


def camera_bag(path: Path, flavour: str, images: int) -> Path:
    """`images` camera images of 512 kB, with ten tf messages between each two."""
    m = Messages(flavour == "ros1")
    msgs = []
    for k in range(images):
        t = T0 + k * 0.1
        msgs.append(("/camera/image_raw", int(t * NS), m.image(t, "camera", 724)))
        for j in range(10):
            tj = t + j * 0.01
            msgs.append(("/tf", int(tj * NS), m.tf_message([Tf(tj, "map", "base", (tj - T0, 0, 0), (0, 0, 0, 1))])))
    return write_bag(path, flavour, msgs)


def bag_size(bag: Path) -> int:
    return bag.stat().st_size if bag.is_file() else sum(p.stat().st_size for p in bag.iterdir())


@pytest.mark.parametrize("flavour", ["ros1", "ros2-db3", "mcap"])
def test_a_bag_of_camera_images_streams(tmp_path, flavour):
    """Memory while importing grows with the pose samples kept, not with the bag: a bag of
    camera images (not chosen) eight times larger peaks at the same Python heap."""
    import tracemalloc

    from memories.importers.rosbag import read_bag

    bags = {n: camera_bag(tmp_path / f"camera{n}", flavour, n) for n in (8, 64)}
    read_bag(bags[8])  # first use imports the reader and its types: not the bag's cost
    peaks = {}
    for n, bag in bags.items():
        tracemalloc.start()
        try:
            doc, _ = read_bag(bag)
            peaks[n] = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert doc["memory"]["meta"]["tf"]["transforms"] == 10 * n
    assert bag_size(bags[64]) > 32_000_000
    assert peaks[64] < peaks[8] + 1_000_000, peaks
    assert peaks[64] < bag_size(bags[64]) / 8


@pytest.mark.parametrize(
    ("bad", "pointer", "says"),
    [
        (Tf(T0 + 0.3, "base", "base", (0, 0, 0), (0, 0, 0, 1)), "/~1tf/3/transforms/1", "its own parent"),
        (Tf(T0 + 0.3, "map", "cup", (0, float("nan"), 0), (0, 0, 0, 1)), "/~1tf/3/transforms/1", "not finite"),
        (Tf(T0 + 0.3, "map", "cup", (0, 0, 0), (0, 0, 0, 2)), "/~1tf/3/transforms/1", "quaternion norm 2"),
    ],
)
def test_a_bad_transform_is_422_pointing_at_its_message(client, tmp_path, bad, pointer, says):
    dynamic = [(int((T0 + k * 0.1) * NS), [Tf(T0 + k * 0.1, "map", "base", (k, 0, 0), (0, 0, 0, 1))]) for k in range(6)]
    dynamic[3][1].append(bad)
    r = upload(client, tf_bag(tmp_path / "bad", "ros2-mcap", dynamic))
    assert r.status_code == 422, r.text
    (err,) = r.json()["errors"]
    assert err["pointer"] == pointer and says in err["detail"], err
    assert client.get("/memories").json()["total"] == 0
