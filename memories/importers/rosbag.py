"""ROS bags (ROS 1 `.bag`, ROS 2 folders with `.db3`/`.mcap` storage, single `.mcap`/`.db3`) -> v1 document.

Read with `rosbags` (pure Python, no ROS install). Messages stream from the bag one at a time and
only the chosen connections are deserialised, so memory grows with the pose samples kept (8
float64 per transform, in compact `array('d')` buffers), never with the bag's size or its image
topics.

Conventions, as tf2 has them:

* `/tf` and `/tf_static` (`tf2_msgs/TFMessage`, or ROS 1 `tf/tfMessage`) become the pose tree. A transform's time is its
  header stamp, not the bag's record time (a zero stamp on `/tf` falls back to the record time
  and is counted in `meta.tf.zero_stamps`). Messages may arrive out of order: samples are
  sorted per frame; a second sample of one frame at an identical stamp is dropped (tf2 ignores
  repeated data), except on `/tf_static` where the latest received wins (tf2's static cache).
* Each run of samples with the same parent and the same source (static or dynamic) becomes one
  v1 pose entry: a re-parented frame gets several entries, and a frame published on both topics
  keeps its static value until its first dynamic sample, without interpolating across the switch.
* **Static transforms hold for the whole memory**: a static sample stamped before the memory's
  start (often 0, or before recording began) is moved to the start, and a frame's first static
  sample always is.
* Extra topics chosen by the user (`TOPIC` or `TOPIC=FRAME`) become frames too: the message's
  header `frame_id` is the parent, the frame is FRAME (default: the topic name without its
  leading `/`). Message types are a registry (`TOPIC_READERS`).
* The header spans the bag (`start`, `end`: the bag's first and last record time, widened to
  every sample kept); `meta.bag` holds the storage, record span, message count and topic list.
* An unreadable bag (a corrupt chunk, a truncated file, a CRC mismatch, fewer messages read than
  its index declares: MCAP readers skip damaged records silently) is a 422 that says so; nothing
  is stored because the memory is built whole before the single store write.
"""

from __future__ import annotations

import math
import re
import shutil
from array import array
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from memories.importers import Imported, Importer, Part, archives, bag_chunks, content_id
from memories.importers.knowrob_mongodump import QUATERNION_REPAIR_TOLERANCE, frame_name
from memories.inflate import Budget, Busy
from memories.scratch import scratch_dir
from memories.validation import InvalidMemory, Limits, TooLarge, Violation, pointer

FORMAT = "robomemory/1"
NAME = "rosbag"
TITLE = "Invalid ROS bag"
TF_TOPICS = {"/tf": False, "/tf_static": True}  # topic -> static
#: tf message types: tf2's, and ROS 1 `tf`'s older `tfMessage` (same fields; pre-Hydro bags, KnowRob's era)
TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"})

#: first bytes of each storage file a bag can come as
MAGIC = {
    b"#ROSBAG V2.0": ".bag",
    b"\x89MCAP0\r\n": ".mcap",
    b"SQLite format 3\x00": ".db3",
}
ARCHIVE_MAGIC = (b"PK\x03\x04", b"\x1f\x8b", b"BZh", b"\xfd7zXZ")
SUFFIXES = (".bag", ".mcap", ".db3")

Progress = Callable[[int, int], None]  # (messages read since the last call, messages in all)
Where = tuple[str | int, ...]  # a message's JSON pointer parts (topic, index, …), joined only for an error


# --------------------------------------------------------------------------- what a bag is


def storage_suffix(head: bytes) -> str | None:
    """`.bag`, `.mcap` or `.db3` from a file's first bytes (None: not a bag storage file)."""
    return next((suffix for magic, suffix in MAGIC.items() if head.startswith(magic)), None)


def is_archive(head: bytes) -> bool:
    return head.startswith(ARCHIVE_MAGIC) or (len(head) > 262 and head[257:262] == b"ustar")


def accepts(filename: str, head: bytes) -> bool:
    """Whether a file (by name or first bytes) is a bag, a bag folder's part or an archived folder."""
    name = PurePosixPath(filename.replace("\\", "/")).name
    return (
        storage_suffix(head) is not None
        or name == "metadata.yaml"
        or name.endswith(SUFFIXES)
        or (is_archive(head) and not name.endswith((".owl", ".bson")))
    )


# --------------------------------------------------------------------------- topic readers


@dataclass(frozen=True)
class Sample:
    parent: str
    stamp: float | None  # None: take the record time
    values: tuple[float, ...]  # x y z qx qy qz qw
    child: str | None = None  # the frame the message names (Odometry, TransformStamped), if any


def _stamp(header: Any) -> float | None:
    t = header.stamp.sec + header.stamp.nanosec * 1e-9
    return t if t > 0 else None


def _pose_values(pose: Any) -> tuple[float, ...]:
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def _transform_values(tr: Any) -> tuple[float, ...]:
    p, q = tr.translation, tr.rotation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def _pose_stamped(msg: Any) -> Iterator[Sample]:
    yield Sample(msg.header.frame_id, _stamp(msg.header), _pose_values(msg.pose))


def _pose_with_covariance(msg: Any) -> Iterator[Sample]:
    yield Sample(msg.header.frame_id, _stamp(msg.header), _pose_values(msg.pose.pose))


def _odometry(msg: Any) -> Iterator[Sample]:
    yield Sample(msg.header.frame_id, _stamp(msg.header), _pose_values(msg.pose.pose), msg.child_frame_id or None)


def _transform_stamped(msg: Any) -> Iterator[Sample]:
    yield Sample(msg.header.frame_id, _stamp(msg.header), _transform_values(msg.transform), msg.child_frame_id or None)


#: message type -> samples of the topic's own frame; add a type with one line
TOPIC_READERS: dict[str, Callable[[Any], Iterator[Sample]]] = {
    "geometry_msgs/msg/PoseStamped": _pose_stamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped": _pose_with_covariance,
    "geometry_msgs/msg/TransformStamped": _transform_stamped,
    "nav_msgs/msg/Odometry": _odometry,
}


@dataclass(frozen=True)
class TopicChoice:
    """A user-chosen extra topic and the frame its messages become: FRAME if given, else the
    `child_frame_id` the message names (Odometry), else the topic without its leading `/`."""

    topic: str
    frame: str | None

    @classmethod
    def parse(cls, spec: str) -> TopicChoice:
        topic, _, frame = spec.partition("=")
        return cls("/" + topic.strip().lstrip("/"), frame.strip() or None)

    def frame_for(self, sample: Sample) -> str:
        return self.frame or (frame_name(sample.child) if sample.child else self.topic.lstrip("/"))


# --------------------------------------------------------------------------- accumulating samples


@dataclass
class FrameSamples:
    """One frame's samples in arrival order, compactly: 8 float64 (t, xyz, xyzw) per row."""

    rows: array = field(default_factory=lambda: array("d"))
    parents: array = field(default_factory=lambda: array("i"))
    static: array = field(default_factory=lambda: array("b"))
    where: list[Where] = field(default_factory=list)  # the frame's first message, for pointers


@dataclass
class TfStats:
    messages: int = 0
    transforms: int = 0
    static: int = 0
    zero_stamps: int = 0
    duplicate_stamps: int = 0
    normalised_quaternions: int = 0
    extra: dict[str, int] = field(default_factory=dict)


#: bytes one sample costs while a bag is read and its series built (8 float64, its parent and
#: source, the sorted copies `series` makes): what the process-wide budget is charged, in steps
HELD_PER_SAMPLE = 208
RESERVE_EVERY = 16_384


class Accumulator:
    """Samples per frame as they stream in; `series()` sorts and splits them once at the end.

    At most `max_samples` are taken (ROBOMEMORY_MAX_SAMPLES): the bound is checked as each
    sample arrives, so a bag of millions of transforms is refused after the first one too many,
    not after all of them are held (repeated stamps count: they are read before tf2's rule
    drops them). `reserve` is charged `HELD_PER_SAMPLE` bytes a sample, ahead, in steps."""

    def __init__(self, max_samples: int | None = None, reserve: Callable[[int], None] | None = None) -> None:
        self.frames: dict[str, FrameSamples] = {}
        self.reserve = reserve
        self.parent_names: list[str] = []
        self._parent_ids: dict[str, int] = {}
        self.stats = TfStats()
        self.count = 0
        self.max_samples = max_samples if max_samples is not None else math.inf

    def add(self, frame: str, parent: str, row: Sequence[float], static: bool, where: Where) -> None:
        """One sample `(t, x, y, z, qx, qy, qz, qw)`; finiteness is checked once per frame in
        `series` (this is the hot loop: nothing here that can wait)."""
        if frame == parent:
            raise InvalidMemory([Violation(pointer(*where), f"frame {frame!r} is its own parent")], TITLE)
        self.count += 1
        if self.count > self.max_samples:
            raise self._too_many(where)
        if self.reserve is not None and self.count % RESERVE_EVERY == 1:
            self.reserve(RESERVE_EVERY * HELD_PER_SAMPLE)
        pid = self._parent_ids.get(parent)
        if pid is None:
            pid = self._parent_ids[parent] = len(self.parent_names)
            self.parent_names.append(parent)
        samples = self.frames.get(frame)
        if samples is None:
            samples = self.frames[frame] = FrameSamples()
            samples.where.append(where)
        samples.rows.extend(row)
        samples.parents.append(pid)
        samples.static.append(static)

    def _too_many(self, where: Where) -> TooLarge:
        detail = (
            f"the bag holds more than {self.max_samples} pose samples, the most one upload may hold "
            "(ROBOMEMORY_MAX_SAMPLES; counted while reading); nothing stored"
        )
        return TooLarge([Violation(pointer(*where), detail)], "Too many samples")

    def span(self) -> tuple[float, float]:
        """(first dynamic stamp, last stamp) of the finite samples (inf, -inf when none)."""
        first, last = math.inf, -math.inf
        for s in self.frames.values():
            t = np.frombuffer(s.rows, dtype=np.float64)[::8]
            ok = np.isfinite(t)
            dynamic = ok & (np.frombuffer(s.static, dtype=np.int8) == 0)
            if dynamic.any():
                first = min(first, float(t[dynamic].min()))
            if ok.any():
                last = max(last, float(t[ok].max()))
        return first, last

    def series(self, start: float) -> list[dict[str, Any]]:
        """Per frame, time-ordered runs of one parent and one source: `{frame, parent, static,
        t, position, orientation}`; static samples before `start` are moved to it."""
        out = []
        for frame in sorted(self.frames):
            s = self.frames[frame]
            rows = np.frombuffer(s.rows, dtype=np.float64).reshape(-1, 8).copy()
            finite = np.isfinite(rows).all(axis=1)
            if not finite.all():
                k = int(np.argmin(finite))
                bad = f"frame {frame!r}: sample {k} is not finite ({rows[k].tolist()})"
                raise InvalidMemory(
                    [Violation(pointer(*s.where[0]), bad)],
                    TITLE,
                )
            parents = np.frombuffer(s.parents, dtype=np.int32)
            static = np.frombuffer(s.static, dtype=np.int8).astype(bool)
            order = np.arange(len(rows))
            if static.any():
                rows[static, 0] = np.maximum(rows[static, 0], start)
                first_static = np.flatnonzero(static)[np.argmin(rows[static, 0])]
                rows[first_static, 0] = start
            # equal stamps: the first received wins on /tf, the latest on /tf_static
            tie = np.where(static, -order, order)
            k = np.lexsort((tie, rows[:, 0]))
            rows, parents, static = rows[k], parents[k], static[k]
            keep = np.ones(len(rows), dtype=bool)
            keep[1:] = rows[1:, 0] != rows[:-1, 0]
            self.stats.duplicate_stamps += int((~keep).sum())
            rows, parents, static = rows[keep], parents[keep], static[keep]
            q = self._quaternions(frame, rows[:, 4:], pointer(*s.where[0]))
            cut = np.flatnonzero((parents[1:] != parents[:-1]) | (static[1:] != static[:-1])) + 1
            for a, b in zip(np.r_[0, cut], np.r_[cut, len(rows)], strict=True):
                out.append(
                    {
                        "frame": frame,
                        "parent": self.parent_names[int(parents[a])],
                        "static": bool(static[a]),
                        "t": rows[a:b, 0].copy(),
                        "position": rows[a:b, 1:4].copy(),
                        "orientation": q[a:b].copy(),
                    }
                )
        return out

    def _quaternions(self, frame: str, q: np.ndarray, where: str) -> np.ndarray:
        norms = np.linalg.norm(q, axis=1)
        bad = np.abs(norms - 1.0) > QUATERNION_REPAIR_TOLERANCE
        if bad.any():
            k = int(np.argmax(bad))
            raise InvalidMemory(
                [Violation(where, f"frame {frame!r}: quaternion norm {norms[k]:.6g} is not 1 (sample {k})")], TITLE
            )
        off = norms != 1.0
        self.stats.normalised_quaternions += int(off.sum())
        return np.where(off[:, None], q / norms[:, None], q)


# --------------------------------------------------------------------------- reading


def _typestore_for(path: Path):
    """Type definitions for bags that embed none (ROS 2 Humble-era `.db3`)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _bag_paths(path: Path) -> list[Path]:
    """What `AnyReader` opens: a ROS 2 folder (with or without `metadata.yaml`), a ROS 1 file
    (or the ROS 1 split files of a folder), or a single `.mcap`/`.db3`."""
    if path.is_file():
        return [path]
    if (path / "metadata.yaml").exists():
        return [path]
    ros1 = sorted(path.glob("*.bag"))
    if ros1:
        return ros1
    storage = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
    if len(storage) == 1:
        return storage
    found = ", ".join(p.name for p in path.iterdir()) or "nothing"
    raise InvalidMemory(
        [Violation("", f"{path.name}: not a bag folder (no metadata.yaml, .bag, .mcap or .db3 file; found {found})")],
        TITLE,
    )


def bag_files(paths: Sequence[Path]) -> list[Path]:
    """The storage files a bag is made of: its content id is theirs, however it was uploaded, so
    a ROS 2 folder and its `.mcap` sent alone are one recording (`metadata.yaml` only indexes
    the storage; `ros2 bag reindex` rewrites it). A folder of no storage file: all its files."""
    files = [f for p in paths for f in ([p] if p.is_file() else sorted(x for x in p.rglob("*") if x.is_file()))]
    return [f for f in files if f.suffix in SUFFIXES] or files


def identity(files: Mapping[str, Part]) -> dict[str, Part]:
    """The parts that identify a bag (its storage files, by name or first bytes), as `bag_files`."""
    kept = {n: p for n, p in files.items() if _is_storage(n, p)}
    return kept or dict(files)


def _is_storage(name: str, part: Part) -> bool:
    if PurePosixPath(name.replace("\\", "/")).suffix in SUFFIXES:
        return True
    if isinstance(part, Path):
        with part.open("rb") as f:
            return storage_suffix(f.read(32)) is not None
    return storage_suffix(bytes(part[:32])) is not None


def storage_name(paths: Sequence[Path]) -> str:
    p = paths[0]
    if p.suffix == ".bag":
        return "rosbag1"
    if p.is_dir():
        kinds = {q.suffix for q in p.iterdir()}
        return "rosbag2-mcap" if ".mcap" in kinds else "rosbag2-sqlite3"
    return "rosbag2-mcap" if p.suffix == ".mcap" else "rosbag2-sqlite3"


def _unreadable(name: str, exc: BaseException, where: str = "") -> InvalidMemory:
    reason = str(exc) or type(exc).__name__
    return InvalidMemory(
        [
            Violation(
                where, f"{name}: the bag cannot be read ({reason}); it may be corrupt or truncated; nothing stored"
            )
        ],
        TITLE,
    )


def _choose_topics(topics: Mapping[str, Any], choices: Sequence[TopicChoice]) -> list[Violation]:
    from difflib import get_close_matches

    problems = []
    for i, c in enumerate(choices):
        if c.topic not in topics:
            close = get_close_matches(c.topic, list(topics), n=3)
            hint = f"; did you mean {', '.join(close)}" if close else f"; the bag has {', '.join(sorted(topics))}"
            problems.append(Violation(f"/topics/{i}", f"the bag has no topic {c.topic!r}{hint}"))
        elif topics[c.topic].msgtype not in TOPIC_READERS and topics[c.topic].msgtype not in TF_TYPES:
            problems.append(
                Violation(
                    f"/topics/{i}",
                    f"topic {c.topic!r} is {topics[c.topic].msgtype}; readable types are "
                    f"{', '.join(sorted([*TOPIC_READERS, *TF_TYPES]))}",
                )
            )
    return problems


def _foreign_tf(connections: Sequence[Any]) -> list[Violation]:
    """`/tf` or `/tf_static` carrying something that is not a tf message: said, not misread."""
    return [
        Violation(
            pointer(c.topic),
            f"{c.topic} carries {c.msgtype}, not a tf message ({', '.join(sorted(TF_TYPES))})",
        )
        for c in connections
        if c.topic in TF_TOPICS and c.msgtype not in TF_TYPES
    ]


def budget_of(files: Sequence[Path], limits: Limits) -> Budget:
    """The byte budget of one import: what its files may decompress and unpack to in all."""
    return Budget.of(
        sum(f.stat().st_size for f in files if f.is_file()),
        most=limits.max_decompressed_bytes,
        ratio=limits.max_decompression_ratio,
        allowance=limits.decompression_allowance,
    )


def read_bag(
    path: str | Path,
    topics: Sequence[str] = (),
    *,
    name: str | None = None,
    progress: Progress | None = None,
    limits: Limits | None = None,
    budget: Budget | None = None,
) -> Imported:
    """v1 document and `.npz`-named pose arrays from a bag on disk (file or folder). With
    `limits`, every chunk the reader will decompress is first streamed against the budget
    (`bag_chunks`), and samples are counted as they are read."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    paths = _bag_paths(path)
    label = path.name if name is None else name  # "": unnamed upload, named for its start time
    choices = [TopicChoice.parse(t) for t in topics if t.strip()]
    limits = limits or Limits()
    budget = budget or budget_of(bag_files(paths), limits)
    most = limits.max_chunk_bytes if limits.max_chunk_bytes is not None else budget.limit
    bounded = budget.bounded or limits.max_chunk_bytes is not None
    with bag_chunks.checked(paths, bag_chunks.Bounds(budget, most), scan=bounded) as readable:
        try:
            reader = AnyReader(readable, default_typestore=_typestore_for(path))
            reader.open()
        except Exception as exc:  # noqa: BLE001 - every reader failure is a bad bag
            raise _unreadable(label, exc) from exc
        try:
            return _read_open(reader, paths, label, choices, progress, limits)
        finally:
            try:
                reader.close()
            except Exception:  # noqa: BLE001,S110 - closing a broken bag must not hide the real error
                pass


def _read_open(
    reader, paths, label: str, choices: Sequence[TopicChoice], progress: Progress | None, limits: Limits
) -> Imported:
    topic_infos = reader.topics
    problems = _choose_topics(topic_infos, choices)
    if problems:
        raise InvalidMemory(problems, "Unknown topic")
    foreign = _foreign_tf(reader.connections)
    if foreign:
        raise InvalidMemory(foreign, TITLE)
    chosen = {c.topic: c for c in choices}
    wanted = [c for c in reader.connections if c.topic in TF_TOPICS or c.topic in chosen]
    if not wanted:
        listing = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topic_infos.items())) or "none"
        raise InvalidMemory(
            [
                Violation(
                    "",
                    f"{label}: no /tf or /tf_static messages and no topics chosen (its topics: {listing}); "
                    "name pose topics with ?topics=/odom,/pose (CLI: --topic)",
                )
            ],
            TITLE,
        )
    total = sum(c.msgcount for c in wanted)
    if progress is not None:
        progress(0, total)
    acc = Accumulator(limits.max_samples, limits.reserve)
    tf_children: set[str] = set()
    topic_frames: dict[str, set[str]] = {}
    count = 0
    per_topic: dict[str, int] = {}
    where: Where = ()
    try:
        for conn, record_ns, raw in reader.messages(connections=wanted):
            count += 1
            index = per_topic[conn.topic] = per_topic.get(conn.topic, -1) + 1
            where = (conn.topic, index)
            msg = reader.deserialize(raw, conn.msgtype)
            record = record_ns * 1e-9
            if conn.msgtype in TF_TYPES:
                static = TF_TOPICS.get(conn.topic, False)
                _add_tf(acc, msg, record, static, where, tf_children)
            else:
                choice = chosen[conn.topic]
                for sample in TOPIC_READERS[conn.msgtype](msg):
                    t = sample.stamp if sample.stamp is not None else record
                    frame = choice.frame_for(sample)
                    topic_frames.setdefault(choice.topic, set()).add(frame)
                    acc.add(frame, frame_name(sample.parent), (t, *sample.values), False, where)
                acc.stats.extra[conn.topic] = acc.stats.extra.get(conn.topic, 0) + 1
            if progress is not None and count % 1000 == 0:
                progress(1000, total)
    except (InvalidMemory, Busy):
        raise
    except Exception as exc:  # noqa: BLE001 - corrupt chunks surface as many exception types
        raise _unreadable(label, exc, pointer(*where)) from exc
    if progress is not None:
        progress(count % 1000, total)
    if total and count != total:  # a damaged chunk whose records the reader skipped without a word
        raise _unreadable(
            label, ValueError(f"its index declares {total} messages on the chosen topics but {count} could be read")
        )
    for topic, frames in topic_frames.items():
        clash = sorted(frames & tf_children)
        if clash:
            raise InvalidMemory(
                [
                    Violation(
                        "/topics",
                        f"{topic} gives frame {clash[0]!r}, which /tf publishes already; "
                        f"name the topic's frame: {topic}=NAME",
                    )
                ],
                TITLE,
            )
    return _document(reader, paths, label, acc, topic_infos, choices, topic_frames)


@lru_cache(maxsize=4096)
def _frame(name: str) -> str:
    return frame_name(name)


def _add_tf(acc: Accumulator, msg: Any, record: float, static: bool, where: Where, children: set[str]) -> None:
    """The transforms of one tf message (the hot loop: attributes read inline, no helper calls)."""
    stats = acc.stats
    transforms = msg.transforms
    stats.messages += 1
    stats.transforms += len(transforms)
    if static:
        stats.static += len(transforms)
    add, known = acc.add, acc.frames
    for k, tr in enumerate(transforms):
        header = tr.header
        try:
            child, parent = _frame(tr.child_frame_id), _frame(header.frame_id)
        except ValueError as exc:
            raise InvalidMemory([Violation(pointer(*where, "transforms", k), str(exc))], TITLE) from exc
        stamp = header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        if t <= 0:
            if static:
                t = 0.0  # moved to the memory's start
            else:
                stats.zero_stamps += 1
                t = record
        children.add(child)
        p, q = tr.transform.translation, tr.transform.rotation
        here = where if child in known and child != parent else (*where, "transforms", k)
        add(child, parent, (t, p.x, p.y, p.z, q.x, q.y, q.z, q.w), static, here)


def _document(reader, paths, label, acc: Accumulator, topic_infos, choices, topic_frames) -> Imported:
    bag_start, bag_end = reader.start_time * 1e-9, reader.end_time * 1e-9
    if reader.message_count == 0:
        bag_start = bag_end = None
    first_dynamic, last_time = acc.span()
    candidates = [x for x in (bag_start, first_dynamic) if x is not None and math.isfinite(x)]
    if not candidates:  # a bag of static transforms only, all stamped 0
        candidates = [max(last_time, 0.0)]
    start = min(candidates)
    end = max(x for x in (start, bag_end, last_time) if x is not None and math.isfinite(x))
    series = acc.series(start)
    if not label:
        from memories.times import format_time

        label = f"ROS bag of {format_time(start)}"
    arrays: dict[str, np.ndarray] = {}
    poses = []
    for i, s in enumerate(series):
        prefix = f"tf/{i}"
        arrays.update(
            {f"{prefix}/t": s["t"], f"{prefix}/position": s["position"], f"{prefix}/orientation": s["orientation"]}
        )
        poses.append({"frame": s["frame"], "parent": s["parent"], "npz": prefix})
    stats = acc.stats
    meta = {
        "source": NAME,
        "bag": {
            "name": label,
            "storage": storage_name(paths),
            "start": bag_start,
            "end": bag_end,
            "duration": None if bag_start is None else bag_end - bag_start,
            "messages": reader.message_count,
            "topics": [{"topic": t, "type": i.msgtype, "messages": i.msgcount} for t, i in sorted(topic_infos.items())],
        },
        "tf": {
            "messages": stats.messages,
            "transforms": stats.transforms,
            "static_transforms": stats.static,
            "zero_stamps_from_record_time": stats.zero_stamps,
            "dropped_duplicate_stamps": stats.duplicate_stamps,
            "normalised_quaternions": stats.normalised_quaternions,
            "static_frames": sorted({s["frame"] for s in series if s["static"]}),
        },
        "topics": [
            {"topic": c.topic, "frames": sorted(topic_frames.get(c.topic, ())), "messages": stats.extra.get(c.topic, 0)}
            for c in choices
        ],
    }
    doc = {
        "format": FORMAT,
        "memory": {
            "id": content_id(bag_files(paths)),
            "name": label,
            "start": start,
            "end": end,
            "time_origin": "unix",
            "meta": meta,
        },
        "poses": poses,
    }
    return doc, arrays


# --------------------------------------------------------------------------- uploaded files


def _safe_member(name: str) -> PurePosixPath | None:
    return archives.member_path(name)


def _bag_root(folder: Path) -> Path:
    """The folder that holds the bag inside an unpacked upload (archives often wrap it in one)."""
    entries = [p for p in folder.iterdir() if not p.name.startswith(".")]
    if len(entries) == 1 and entries[0].is_dir():
        return _bag_root(entries[0])
    if len(entries) == 1 and entries[0].is_file():
        return entries[0]
    return folder


@contextmanager
def materialised(
    files: Mapping[str, Path], budget: Budget | None = None, limits: Limits | None = None
) -> Iterator[Path]:
    """The uploaded parts (name -> file on disk) laid out as a bag path rosbags can open.

    One part is a bag file (its kind from its first bytes, whatever it is called) or an archive
    of a bag folder (unpacked within `budget` and the limits' member count: `archives`); several
    parts are the files of one ROS 2 folder (`metadata.yaml`, storage files).
    """
    limits = limits or Limits()
    budget = budget or budget_of(list(files.values()), limits)
    with scratch_dir("bag") as tmp:
        root = Path(tmp) / "bag"
        root.mkdir()
        if len(files) == 1:
            ((name, src),) = files.items()
            head = src.open("rb").read(512)
            suffix = storage_suffix(head)
            if suffix is not None:
                stem = PurePosixPath(name.replace("\\", "/")).stem or "upload"
                target = root / f"{stem}{suffix}"
                _link_or_copy(src, target)
                yield target
                return
            if is_archive(head):
                scratch = Path(tmp) / "layer"
                scratch.mkdir()
                archives.unpack(src, root, budget, limits.max_archive_members, scratch, name or "the archive")
                for leftover in scratch.iterdir():
                    leftover.unlink()
                yield _bag_root(root)
                return
            raise InvalidMemory(
                [
                    Violation(
                        "",
                        f"{name or 'the body'} is not a ROS bag: not ROS 1 (#ROSBAG V2.0), MCAP, SQLite "
                        "(.db3) nor a zip/tar of a ROS 2 bag folder",
                    )
                ],
                TITLE,
            )
        for name, src in files.items():
            member = _safe_member(name)
            if member is None:
                raise InvalidMemory([Violation(f"/{name}", "part names must be relative paths")], TITLE)
            target = root / member.name  # the folder's files sit side by side
            _link_or_copy(src, target)
        yield root


def _link_or_copy(src: Path, target: Path) -> None:
    try:
        target.hardlink_to(src)
    except OSError:
        shutil.copyfile(src, target)


def import_paths(
    files: Mapping[str, Path],
    name: str | None = None,
    *,
    topics: Sequence[str] = (),
    progress: Progress | None = None,
    limits: Limits | None = None,
) -> Imported:
    """The registry's `read`: parts on disk (REST spools bodies to temporary files, the CLI
    passes the files themselves), one bag or the files of one ROS 2 bag folder. One byte budget
    (from the parts' size and `limits`) covers unpacking an archive and every chunk inside."""
    limits = limits or Limits()
    budget = budget_of(list(files.values()), limits)
    with materialised(files, budget, limits) as bag:
        return read_bag(
            bag, topics, name=name or _default_name(files, bag), progress=progress, limits=limits, budget=budget
        )


def _default_name(files: Mapping[str, Path], bag: Path) -> str:
    """The file stem or folder name; "" when the upload names nothing (a raw body)."""
    names = [PurePosixPath(n.replace("\\", "/")) for n in files if n]
    if len(names) == 1 and bag.is_file():
        return names[0].stem
    if names and all(len(n.parts) > 1 for n in names) and len({n.parts[0] for n in names}) == 1:
        return names[0].parts[0]
    storage = sorted(n for n in names if n.suffix in (".db3", ".mcap"))
    if storage:  # ROS 2 names its storage files after the folder: run7_0.db3
        return re.sub(r"_\d+$", "", storage[0].stem)
    if len(names) == 1:
        return names[0].name.split(".")[0]
    return ""


#: a pose source: its frames join an OWL narrative given with it
IMPORTER = Importer(
    NAME,
    accepts,
    import_paths,
    identity=identity,
    reads_paths=True,
    options=frozenset({"topics", "progress", "limits"}),
    role="poses",
)
