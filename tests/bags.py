"""Real ROS bags for tests and benchmarks, written with `rosbags`' own writers.

`write_bag(path, flavour, messages)` writes one bag of the given flavour: `ros1` (a `.bag`
file), `ros2-db3` and `ros2-mcap` (ROS 2 folders with `metadata.yaml`), `mcap` (a single
`.mcap` file). `messages` are `(topic, record_ns, msg)` in record order, built with `tf_message`,
`pose_stamped`, `odometry` for either ROS version.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC
from pathlib import Path
from typing import Any

FLAVOURS = ("ros1", "ros2-db3", "ros2-mcap", "mcap")
TF_TYPE = "tf2_msgs/msg/TFMessage"
LEGACY_TF_TYPE = "tf/msg/tfMessage"  # ROS 1 tf's own message, before tf2
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
ODOM_TYPE = "nav_msgs/msg/Odometry"


@dataclass(frozen=True)
class Tf:
    """One transform: `child` in `parent` at stamp `t` (seconds; 0 = unstamped)."""

    t: float
    parent: str
    child: str
    xyz: Sequence[float]
    q: Sequence[float]  # x y z w


def typestore(ros1: bool):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    for name in (TF_TYPE, LEGACY_TF_TYPE):
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", name))
    return store


class Messages:
    """Message builders for one ROS version (headers differ: ROS 1 has `seq`); ROS 1 tf messages
    may be `tf/tfMessage` (`legacy_tf`) as older bags have them."""

    def __init__(self, ros1: bool, legacy_tf: bool = False):
        self.ros1 = ros1
        self.tf_type = LEGACY_TF_TYPE if legacy_tf else TF_TYPE
        self.store = typestore(ros1)
        self.T = self.store.types

    def _time(self, t: float):
        sec = int(t)
        return self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))

    def header(self, t: float, frame: str):
        kw: dict[str, Any] = {"stamp": self._time(t), "frame_id": frame}
        if self.ros1:
            kw["seq"] = 0
        return self.T["std_msgs/msg/Header"](**kw)

    def _transform(self, xyz, q):
        T = self.T
        return T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )

    def _pose(self, xyz, q):
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )

    def tf_message(self, transforms: Iterable[Tf]):
        T = self.T
        return T[self.tf_type](
            transforms=[
                T["geometry_msgs/msg/TransformStamped"](
                    header=self.header(x.t, x.parent), child_frame_id=x.child, transform=self._transform(x.xyz, x.q)
                )
                for x in transforms
            ]
        )

    def pose_stamped(self, t: float, frame: str, xyz, q):
        return self.T[POSE_TYPE](header=self.header(t, frame), pose=self._pose(xyz, q))

    def image(self, t: float, frame: str, side: int):
        """A `side` x `side` mono8 camera image (a bag's bulk: what an import must not hold)."""
        import numpy as np

        data = np.random.default_rng(int(t * 1000) % 2**32).integers(0, 255, side * side, dtype=np.uint8)
        return self.T["sensor_msgs/msg/Image"](
            header=self.header(t, frame),
            height=side,
            width=side,
            encoding="mono8",
            is_bigendian=0,
            step=side,
            data=data,
        )

    def odometry(self, t: float, frame: str, child: str, xyz, q):
        import numpy as np

        T = self.T
        cov = np.zeros(36)
        return T[ODOM_TYPE](
            header=self.header(t, frame),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(xyz, q), covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                ),
                covariance=cov,
            ),
        )


def type_name(msg: Any) -> str:
    return msg.__msgtype__


def write_messages(writer: Any, store: Any, serialize: Any, messages: Iterable[tuple[str, int, Any]]) -> None:
    """Open `writer` and write each (topic, time in ns, message), one connection per topic."""
    connections: dict[str, Any] = {}
    with writer:
        for topic, record_ns, msg in messages:
            conn = connections.get(topic)
            if conn is None:
                conn = connections[topic] = writer.add_connection(topic, type_name(msg), typestore=store)
            writer.write(conn, record_ns, serialize(msg, type_name(msg)))


def write_bag(path: Path, flavour: str, messages: Iterable[tuple[str, int, Any]], *, compress: bool = False) -> Path:
    """Write `(topic, record_ns, msg)` messages as a bag of `flavour`; returns what to import."""
    if flavour not in FLAVOURS:
        raise ValueError(f"flavour must be one of {FLAVOURS}")
    ros1 = flavour == "ros1"
    store = typestore(ros1)
    if ros1:
        from rosbags.rosbag1 import Writer

        target = path.with_suffix(".bag")
        writer = Writer(target)
        if compress:
            writer.set_compression(Writer.CompressionFormat.BZ2)
        serialize = store.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        target = path if flavour != "mcap" else path.with_name(path.name + "-folder")
        plugin = StoragePlugin.SQLITE3 if flavour == "ros2-db3" else StoragePlugin.MCAP
        writer = Writer(target, version=9, storage_plugin=plugin)
        serialize = store.serialize_cdr
    write_messages(writer, store, serialize, messages)
    if flavour == "mcap":
        (single,) = target.glob("*.mcap")
        out = path.with_suffix(".mcap")
        shutil.move(single, out)
        shutil.rmtree(target)
        return out
    return target


def tf_bag(
    path: Path,
    flavour: str,
    dynamic: Iterable[tuple[int, Sequence[Tf]]],
    static: Iterable[tuple[int, Sequence[Tf]]] = (),
) -> Path:
    """A bag of `/tf` and `/tf_static` messages given as `(record_ns, [Tf, …])`, record order."""
    m = Messages(flavour == "ros1")
    msgs = [("/tf", ns, m.tf_message(tfs)) for ns, tfs in dynamic]
    msgs += [("/tf_static", ns, m.tf_message(tfs)) for ns, tfs in static]
    msgs.sort(key=lambda x: x[1])
    return write_bag(path, flavour, msgs)


def tf_dump_rows(docs: Iterable[Mapping[str, Any]], record: str = "stamp") -> list[tuple[int, str, Tf]]:
    """A KnowRob/mongodump tf recording (one TransformStamped document each, as `mongodump` of
    `roslog.tf` holds it) as `(record_ns, topic, Tf)` in record order, the way a bridge would
    replay it: each document on the topic it was logged from (`__topic`: `tf` or `tf_static`),
    recorded at its header stamp (`record="stamp"`; an unstamped one when it was logged) or when
    the logger stored it (`record="recorded"`, `__recorded`: later, and out of stamp order); ties
    keep dump order."""
    rows = []
    for d in docs:
        tr, rot = d["transform"]["translation"], d["transform"]["rotation"]
        t = unix_seconds(d["header"]["stamp"])
        logged = unix_seconds(d.get("__recorded", d["header"]["stamp"]))
        at = logged if record == "recorded" or t <= 0 else t  # an unstamped static: recorded when logged
        topic = "/" + str(d.get("__topic") or "tf").strip("/")
        tf = Tf(
            t,
            d["header"]["frame_id"],
            d["child_frame_id"],
            (tr["x"], tr["y"], tr["z"]),
            (rot["x"], rot["y"], rot["z"], rot["w"]),
        )
        rows.append((round(at * 1e9), topic, tf))
    rows.sort(key=lambda r: r[0])
    return rows


def tf_dump_bag(
    docs: Iterable[Mapping[str, Any]],
    path: Path,
    flavour: str,
    *,
    record: str = "stamp",
    group: bool = False,
    legacy_tf: bool = False,
) -> Path:
    """A tf recording (`tf_dump_rows`) written as a bag of `flavour`. `group` packs the
    transforms of one stamp and record time into one TFMessage, as tf broadcasters do;
    `legacy_tf` writes ROS 1 `tf/tfMessage`."""
    m = Messages(flavour == "ros1", legacy_tf=legacy_tf)
    batches: dict[tuple[int, str, float], list[Tf]] = {}
    for k, (ns, topic, tf) in enumerate(tf_dump_rows(docs, record)):
        batches.setdefault((ns, topic, tf.t) if group else (ns, topic, k), []).append(tf)
    msgs = [(topic, ns, m.tf_message(tfs)) for (ns, topic, _), tfs in batches.items()]
    return write_bag(path, flavour, msgs)


def unix_seconds(value: Any) -> float:
    """A BSON date (naive UTC datetime) or a number as unix seconds."""
    from datetime import datetime

    if isinstance(value, datetime):
        aware = value if value.tzinfo else value.replace(tzinfo=UTC)
        return aware.timestamp()
    return float(value)


# --------------------------------------------------------------------------- compressed bags and bombs

ROS1_COMPRESSION = {"bz2": "BZ2", "lz4": "LZ4"}
STRING_TYPE = "std_msgs/msg/String"


def compressed_ros1_bag(
    path: Path, codec: str, messages: Iterable[tuple[str, int, Any]], *, chunk_bytes: int = 1 << 20
) -> Path:
    """A ROS 1 bag of `messages` with `codec` (bz2, lz4) chunks of about `chunk_bytes` each."""
    from rosbags.rosbag1 import Writer

    store = typestore(True)
    target = path.with_suffix(".bag")
    writer = Writer(target)
    writer.set_compression(getattr(Writer.CompressionFormat, ROS1_COMPRESSION[codec]))
    writer.chunk_threshold = chunk_bytes
    write_messages(writer, store, store.serialize_ros1, messages)
    return target


def padding(ros1: bool, t: float, size: int) -> Any:
    """A `std_msgs/String` of `size` zero characters: what a compressed bomb is made of."""
    return typestore(ros1).types[STRING_TYPE](data="\0" * size)


def ros1_bomb(path: Path, codec: str, inflated: int) -> Path:
    """A small ROS 1 bag whose one `codec` chunk decompresses to about `inflated` bytes: one tf
    message and a string of zeros, in one chunk."""
    m = Messages(True)
    tf = m.tf_message([Tf(1.0, "map", "base", (0, 0, 0), (0, 0, 0, 1))])
    msgs = [("/tf", 1_000_000_000, tf), ("/junk", 1_000_000_001, padding(True, 1.0, inflated))]
    return compressed_ros1_bag(path, codec, msgs, chunk_bytes=inflated + (1 << 20))


def many_transforms_bag(path: Path, codec: str, count: int, per_message: int = 100) -> Path:
    """A ROS 1 bag of `count` identical transforms (one stamp: all but one are tf2 repeats),
    `per_message` to a message, `codec` chunks: tiny compressed, millions of samples read."""
    m = Messages(True)
    tf = m.tf_message([Tf(1.0, "map", "base", (0, 0, 0), (0, 0, 0, 1))] * per_message)
    msgs = (("/tf", 1_000_000_000 + k, tf) for k in range(count // per_message))
    return compressed_ros1_bag(path, codec, msgs, chunk_bytes=8 << 20)


def _mcap_records(data: bytes, start: int, end: int) -> Iterable[tuple[int, bytes]]:
    pos = start
    while pos < end:
        op, length = data[pos], int.from_bytes(data[pos + 1 : pos + 9], "little")
        yield op, data[pos + 9 : pos + 9 + length]
        pos += 9 + length


def _mcap_record(op: int, body: bytes) -> bytes:
    return bytes([op]) + len(body).to_bytes(8, "little") + body


def _mcap_compress(codec: str, data: bytes) -> bytes:
    if codec == "lz4":
        import lz4.frame

        return lz4.frame.compress(data)
    if codec == "zstd":
        from backports import zstd

        return zstd.compress(data)
    return data


def mcap_chunked(src: Path, dst: Path, codec: str, *, extra: bytes = b"", declared: int | None = None) -> Path:
    """`src` (an uncompressed MCAP file rosbags wrote) rewritten with its messages in one `codec`
    chunk (lz4, zstd, "" for none) and no summary: readers scan it. `extra` bytes are appended
    inside the chunk (a bomb's padding: records of opcode 0 the readers skip); `declared` is
    the uncompressed size the chunk claims (default: the true one)."""
    data = src.read_bytes()
    header_len = int.from_bytes(data[9:17], "little")
    data_start = 8 + 9 + header_len
    summary = int.from_bytes(data[-37 + 9 : -37 + 17], "little")
    data_end = summary or len(data) - 37
    top, inner = [], []
    for op, body in _mcap_records(data, data_start, data_end):
        if op in (0x03, 0x04):
            top.append(_mcap_record(op, body))
        elif op == 0x06:
            comp_len = int.from_bytes(body[28:32], "little")
            records_at = 32 + comp_len + 8
            for iop, ibody in _mcap_records(body, records_at, len(body)):
                if iop in (0x03, 0x04, 0x05):
                    (top if iop != 0x05 else inner).append(_mcap_record(iop, ibody))
    plain = b"".join(inner)
    if extra:
        plain += _mcap_record(0x00, extra)
    packed = _mcap_compress(codec, plain)
    name = codec.encode()
    chunk = (
        (0).to_bytes(8, "little")
        + (2**62).to_bytes(8, "little")
        + (len(plain) if declared is None else declared).to_bytes(8, "little")
        + (0).to_bytes(4, "little")
        + len(name).to_bytes(4, "little")
        + name
        + len(packed).to_bytes(8, "little")
        + packed
    )
    out = data[:data_start] + b"".join(top) + _mcap_record(0x06, chunk) + _mcap_record(0x0F, b"\0\0\0\0")
    footer = _mcap_record(0x02, b"\0" * 20)
    dst.write_bytes(out + footer + b"\x89MCAP0\r\n")
    return dst


def mcap_bomb(tmp: Path, codec: str, inflated: int) -> Path:
    """A small single `.mcap` whose one `codec` chunk holds a tf message and `inflated` zero bytes."""
    m = Messages(False)
    tf = m.tf_message([Tf(1.0, "map", "base", (0, 0, 0), (0, 0, 0, 1))])
    plain = write_bag(tmp / "plain", "mcap", [("/tf", 1_000_000_000, tf)])
    return mcap_chunked(plain, tmp / f"bomb-{codec}.mcap", codec, extra=b"\0" * inflated)


def interleaved_ros1_bag(path: Path, codec: str, per_chunk: int, chunk_bytes: int = 64 << 10) -> Path:
    """Two `codec` chunks whose message times interleave (odd stamps in the first, even in the
    second): a reader visiting messages in time order decompresses a chunk for every message."""
    m = Messages(True)

    def tf(k: int) -> tuple[str, int, Any]:
        t = 1.0 + k * 0.001
        return ("/tf", round(t * 1e9), m.tf_message([Tf(t, "map", "base", (k, 0, 0), (0, 0, 0, 1))]))

    msgs = [tf(2 * k + 1) for k in range(per_chunk)] + [tf(2 * k) for k in range(per_chunk)]
    return compressed_ros1_bag(path, codec, msgs, chunk_bytes=chunk_bytes)
