"""Embedded default store: one SQLite database (WAL) in a directory.

Items are JSON documents with indexed columns (memory, kind, type, start, end); series are
time-bucketed float64 blobs (`memories.series`), never one row per sample. A memory is written in
one transaction, so a crash mid-upload rolls back to the previous state on the next open
(SQLite's journal is the staging area). Connections are per thread; writes serialise on a lock
and, across processes, on SQLite's own write lock (`BEGIN IMMEDIATE`). A multi-statement read
(`load_memory`) runs in one read transaction, which WAL keeps on one committed snapshot.

The layout is versioned (`PRAGMA user_version`): opening a store written by an older version
adds what is missing in place (`migrate`); every step only adds columns or indexes and fills
them from the stored headers, so old files stay readable and nothing is rewritten.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Collection, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import orjson

from core.model import Derived, Memory
from memories import series
from memories.store.base import (
    Access,
    ConcurrentWrite,
    ItemRow,
    MemoryExists,
    MemoryFilter,
    MemoryNotFound,
    SeriesSnapshot,
    Store,
    VersionGone,
    item_rows,
    new_revision,
    series_infos,
    split_memory,
)

SCHEMA = """
CREATE TABLE IF NOT EXISTS memories (
    id TEXT PRIMARY KEY, agent TEXT, environment TEXT, start REAL, "end" REAL,
    has_failures INTEGER NOT NULL, revision TEXT, header TEXT NOT NULL,
    owner TEXT, public INTEGER NOT NULL DEFAULT 1);
CREATE INDEX IF NOT EXISTS memories_start ON memories(start, id);
CREATE TABLE IF NOT EXISTS items (
    memory TEXT NOT NULL, kind TEXT NOT NULL, seq INTEGER NOT NULL, id TEXT, type TEXT,
    start REAL, "end" REAL, doc TEXT NOT NULL, PRIMARY KEY (memory, kind, seq)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS items_type ON items(memory, kind, type);
CREATE INDEX IF NOT EXISTS items_time ON items(memory, kind, start);
CREATE INDEX IF NOT EXISTS items_id ON items(memory, kind, id);
CREATE TABLE IF NOT EXISTS buckets (
    memory TEXT NOT NULL, kind TEXT NOT NULL, segment INTEGER NOT NULL, idx INTEGER NOT NULL,
    key TEXT NOT NULL, t_first REAL, t_last REAL, n INTEGER, width INTEGER,
    t BLOB NOT NULL, v BLOB NOT NULL, next BLOB,
    PRIMARY KEY (memory, kind, segment, idx)) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS docs (
    collection TEXT NOT NULL, name TEXT NOT NULL, doc TEXT NOT NULL, PRIMARY KEY (collection, name));
"""

INF = float("inf")
#: layout version written by this code (`PRAGMA user_version`)
LAYOUT_VERSION = 2
#: (version reached, what it adds, statements) - applied in order to older files
MIGRATIONS: tuple[tuple[int, str, tuple[str, ...]], ...] = (
    (
        1,
        "revision column",
        (
            "ALTER TABLE memories ADD COLUMN revision TEXT",
            "UPDATE memories SET revision = json_extract(header, '$.revision')",
        ),
    ),
    (
        2,
        "access columns (owner group, public)",
        (
            "ALTER TABLE memories ADD COLUMN owner TEXT",
            "ALTER TABLE memories ADD COLUMN public INTEGER NOT NULL DEFAULT 1",
            "UPDATE memories SET owner = json_extract(header, '$.access.group'),"
            " public = coalesce(json_extract(header, '$.access.public'), 1)",
        ),
    ),
)


def decode(text: str) -> Any:
    """A stored JSON document: by orjson (several times faster on the many small item documents
    a listing reads), by the standard library for what orjson refuses (`Infinity`, integers past
    64 bits), which `json.dumps` may have written."""
    try:
        return orjson.loads(text)
    except orjson.JSONDecodeError:
        return json.loads(text)


class SQLiteStore(Store):
    name = "sqlite"
    local_reads = True  # WAL: a read never waits for a writer

    def __init__(self, directory: str | Path, filename: str = "robomemory.sqlite3"):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / filename
        self._local = threading.local()
        self._write_lock = threading.Lock()
        self.migrate()
        self._conn().executescript(SCHEMA)

    def migrate(self) -> list[str]:
        """Bring an older file up to `LAYOUT_VERSION` in place; what was done (empty: nothing)."""
        conn = self._conn()
        done: list[str] = []
        with self._write_lock:
            conn.execute("BEGIN IMMEDIATE")
            try:
                tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
                version = conn.execute("PRAGMA user_version").fetchone()[0]
                if "memories" not in tables:
                    version = LAYOUT_VERSION  # a new file gets the current layout from SCHEMA
                elif version == 0:  # files before versioning: infer from their columns
                    columns = {r[1] for r in conn.execute("PRAGMA table_info(memories)")}
                    version = 2 if "public" in columns else 1 if "revision" in columns else 0
                for reached, what, statements in MIGRATIONS:
                    if version < reached:
                        for sql in statements:
                            conn.execute(sql)
                        done.append(what)
                conn.execute(f"PRAGMA user_version = {max(version, LAYOUT_VERSION)}")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
        return done

    def lock_scope(self) -> str:
        return str(self.path.resolve())

    # ------------------------------------------------------------------ plumbing
    def _conn(self) -> sqlite3.Connection:
        conn = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute("PRAGMA busy_timeout=30000")
            self._local.conn = conn
        return conn

    @contextmanager
    def snapshot(self) -> Iterator[None]:
        """One read transaction on this thread's connection (nested calls share the outer one)."""
        conn = self._conn()
        if conn.in_transaction:
            yield
            return
        conn.execute("BEGIN")
        try:
            yield
        finally:
            conn.execute("COMMIT")

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        with self._write_lock:
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    @staticmethod
    def _insert_items(conn: sqlite3.Connection, memory_id: str, rows: Sequence[ItemRow]) -> None:
        conn.executemany(
            'INSERT INTO items (memory, kind, seq, id, type, start, "end", doc) VALUES (?,?,?,?,?,?,?,?)',
            ((memory_id, r.kind, r.seq, r.id, r.type, r.start, r.end, json.dumps(r.doc)) for r in rows),
        )

    @staticmethod
    def _put_header(conn: sqlite3.Connection, head: dict[str, Any]) -> None:
        conn.execute(
            "INSERT OR REPLACE INTO memories"
            ' (id, agent, environment, start, "end", has_failures, revision, header, owner, public)'
            " VALUES (?,?,?,?,?,?,?,?,?,?)",
            (
                head["id"],
                head.get("agent"),
                head.get("environment"),
                head["start"],
                head["end"],
                int(head["counts"].get("failures", 0) > 0),
                head.get("revision"),
                json.dumps(head),
                Access.of(head).group,
                int(Access.of(head).public),
            ),
        )

    @staticmethod
    def _check_revision(conn: sqlite3.Connection, memory_id: str, expected: str | None) -> tuple[Any, ...] | None:
        """The stored (revision, owner, public) row; raises when a read-modify-write lost its base."""
        row: tuple[Any, ...] | None = conn.execute(
            "SELECT revision, owner, public FROM memories WHERE id=?", (memory_id,)
        ).fetchone()
        if expected is not None:
            if row is None:
                raise MemoryNotFound(memory_id)
            if row[0] != expected:
                raise ConcurrentWrite(f"memory {memory_id!r} changed since it was read")
        return row

    @staticmethod
    def _delete(conn: sqlite3.Connection, memory_id: str) -> int:
        n = conn.execute("DELETE FROM memories WHERE id=?", (memory_id,)).rowcount
        conn.execute("DELETE FROM items WHERE memory=?", (memory_id,))
        conn.execute("DELETE FROM buckets WHERE memory=?", (memory_id,))
        return n

    # ---------------------------------------------------------------- primitives
    def put_memory(
        self,
        memory: Memory,
        derived: Derived,
        *,
        replace: bool = False,
        expected_revision: str | None = None,
        access: Access | None = None,
    ) -> None:
        head, rows, buckets = split_memory(memory, derived)
        with self._transaction() as conn:
            exists = self._check_revision(conn, memory.id, expected_revision)
            if exists and not replace:
                raise MemoryExists(memory.id)
            if access is None and exists:
                access = Access(exists[1], bool(exists[2]))
            head["access"] = (access or Access()).as_dict()
            self._delete(conn, memory.id)
            self._insert_items(conn, memory.id, rows)
            conn.executemany(
                "INSERT INTO buckets (memory, kind, segment, idx, key, t_first, t_last, n, width, t, v, next)"
                " VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    (
                        memory.id,
                        r["kind"],
                        r["segment"],
                        r["index"],
                        r["key"],
                        r["t_first"],
                        r["t_last"],
                        r["n"],
                        r["width"],
                        r["t"],
                        r["v"],
                        r["next"],
                    )
                    for r in (b.to_record() for b in buckets)
                ),
            )
            self._put_header(conn, head)

    def replace_derived(self, memory_id: str, derived: Derived, *, expected_revision: str | None = None) -> None:
        with self._transaction() as conn:
            self._check_revision(conn, memory_id, expected_revision)
            row = conn.execute("SELECT header FROM memories WHERE id=?", (memory_id,)).fetchone()
            if row is None:
                raise MemoryNotFound(memory_id)
            head = json.loads(row[0])
            for kind, items in derived.items():
                conn.execute("DELETE FROM items WHERE memory=? AND kind=?", (memory_id, kind))
                self._insert_items(conn, memory_id, item_rows(kind, items))
                head["counts"][kind] = len(items)
            head["revision"] = new_revision()
            self._put_header(conn, head)

    def delete_memory(self, memory_id: str) -> bool:
        with self._transaction() as conn:
            return self._delete(conn, memory_id) > 0

    def set_access(self, memory_id: str, access: Access) -> None:
        with self._transaction() as conn:
            row = conn.execute("SELECT header FROM memories WHERE id=?", (memory_id,)).fetchone()
            if row is None:
                raise MemoryNotFound(memory_id)
            head = json.loads(row[0])
            head["access"] = access.as_dict()
            head["revision"] = new_revision()
            self._put_header(conn, head)

    def revision(self, memory_id: str) -> str | None:
        row = self._conn().execute("SELECT revision FROM memories WHERE id=?", (memory_id,)).fetchone()
        return None if row is None else row[0]

    def header(self, memory_id: str) -> dict[str, Any] | None:
        row = self._conn().execute("SELECT header FROM memories WHERE id=?", (memory_id,)).fetchone()
        return None if row is None else decode(row[0])

    def list_headers(self, flt: MemoryFilter, offset: int = 0, limit: int = 50) -> tuple[list[dict[str, Any]], int]:
        where: list[str] = []
        args: list[Any] = []
        for column, value in (("agent", flt.agent), ("environment", flt.environment)):
            if value is not None:
                where.append(f"{column} = ?")
                args.append(value)
        if flt.start_after is not None:
            where.append("start >= ?")
            args.append(flt.start_after)
        if flt.end_before is not None:
            where.append('"end" <= ?')
            args.append(flt.end_before)
        if flt.has_failures is not None:
            where.append("has_failures = ?")
            args.append(int(flt.has_failures))
        if flt.readable is not None and not flt.readable.every:
            where.append("(public = 1 OR owner = ?)")
            args.append(flt.readable.group)
        if flt.readable is not None:
            if flt.readable.ids is not None:
                ids = sorted(flt.readable.ids)
                where.append(f"id IN ({','.join('?' * len(ids))})" if ids else "0")
                args += ids
        clause = (" WHERE " + " AND ".join(where)) if where else ""
        conn = self._conn()
        total = conn.execute(f"SELECT COUNT(*) FROM memories{clause}", args).fetchone()[0]
        rows = conn.execute(
            f"SELECT header FROM memories{clause} ORDER BY start, id LIMIT ? OFFSET ?", [*args, limit, offset]
        ).fetchall()
        return [decode(r[0]) for r in rows], total

    def items(
        self,
        memory_id: str,
        kind: str,
        *,
        types: Collection[str] | None = None,
        t_min: float | None = None,
        t_max: float | None = None,
        ids: Collection[str] | None = None,
    ) -> list[dict[str, Any]]:
        sql = "SELECT doc FROM items WHERE memory=? AND kind=?"
        args: list[Any] = [memory_id, kind]
        for column, values in (("type", types), ("id", ids)):
            if values is not None:
                values = list(values)
                sql += f" AND {column} IN ({','.join('?' * len(values))})"
                args += values
        if t_min is not None or t_max is not None:
            sql += " AND start IS NOT NULL"  # an item without a time has no interval to intersect
        if t_max is not None:
            sql += " AND start <= ?"
            args.append(t_max)
        if t_min is not None:
            sql += ' AND coalesce("end", ?) >= ?'
            args += [INF, t_min]
        sql += " ORDER BY seq"
        with self.snapshot():
            rows = self._conn().execute(sql, args).fetchall()
            if not rows:
                self._require(memory_id)
        return [decode(r[0]) for r in rows]

    def _require(self, memory_id: str) -> None:
        """`MemoryNotFound` unless the memory exists (in the caller's read transaction: an
        empty result and a memory deleted meanwhile are told apart on one snapshot)."""
        if self._conn().execute("SELECT 1 FROM memories WHERE id=?", (memory_id,)).fetchone() is None:
            raise MemoryNotFound(memory_id)

    def series_snapshot(self, memory_id: str, kind: str | None = None) -> SeriesSnapshot:
        """Pinned by checking the revision inside the read transaction of the buckets: a write
        of another connection (or process) commits either before it (VersionGone) or after."""
        head = self.header(memory_id)
        if head is None:
            raise MemoryNotFound(memory_id)
        revision = head["revision"]

        def read(refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
            conn = self._conn()
            if conn.in_transaction:  # a caller's transaction already isolates the reads
                return self._pinned_read(conn, memory_id, revision, refs)
            conn.execute("BEGIN")
            try:
                return self._pinned_read(conn, memory_id, revision, refs)
            finally:
                conn.execute("COMMIT")

        return SeriesSnapshot(memory_id, revision, series_infos(head, kind), read)

    def _pinned_read(
        self, conn: sqlite3.Connection, memory_id: str, revision: str, refs: Sequence[tuple[str, int, int]]
    ) -> list[series.Bucket]:
        row = conn.execute("SELECT revision FROM memories WHERE id=?", (memory_id,)).fetchone()
        if row is None or row[0] != revision:
            raise VersionGone(memory_id)
        return self.read_buckets(memory_id, refs)

    def read_buckets(self, memory_id: str, refs: Sequence[tuple[str, int, int]]) -> list[series.Bucket]:
        """One statement per 200 refs; each UNION ALL branch is a primary-key lookup (an OR chain
        would make SQLite scan every bucket of the memory)."""
        out: list[series.Bucket] = []
        conn = self._conn()
        branch = (
            "SELECT kind, key, segment, idx, n, width, t, v, next FROM buckets"
            " WHERE memory=? AND kind=? AND segment=? AND idx=?"
        )
        chunk = 200  # SQLite allows 500 compound SELECT terms
        with self.snapshot():  # every chunk from one committed state
            for i in range(0, len(refs), chunk):
                part = refs[i : i + chunk]
                args: list[Any] = []
                for kind, segment, index in part:
                    args += [memory_id, kind, segment, index]
                rows = conn.execute(" UNION ALL ".join([branch] * len(part)), args)
                out.extend(
                    series.Bucket.from_record(
                        {
                            "kind": k,
                            "key": key,
                            "segment": sg,
                            "index": ix,
                            "n": n,
                            "width": w,
                            "t": t,
                            "v": v,
                            "next": nx,
                        }
                    )
                    for k, key, sg, ix, n, w, t, v, nx in rows
                )
            if not out:
                self._require(memory_id)
        return out

    def put_doc(
        self,
        collection: str,
        name: str,
        doc: dict[str, Any],
        *,
        replace: bool = True,
        expected: Mapping[str, Any] | None = None,
    ) -> bool:
        verb = "INSERT OR REPLACE" if replace else "INSERT OR IGNORE"
        with self._transaction() as conn:
            if expected is not None:
                row = conn.execute("SELECT doc FROM docs WHERE collection=? AND name=?", (collection, name)).fetchone()
                if row is None or decode(row[0]) != expected:
                    return False
            return conn.execute(f"{verb} INTO docs VALUES (?,?,?)", (collection, name, json.dumps(doc))).rowcount > 0

    def get_doc(self, collection: str, name: str) -> dict[str, Any] | None:
        row = self._conn().execute("SELECT doc FROM docs WHERE collection=? AND name=?", (collection, name)).fetchone()
        return None if row is None else json.loads(row[0])

    def list_docs(self, collection: str) -> list[str]:
        rows = self._conn().execute("SELECT name FROM docs WHERE collection=? ORDER BY name", (collection,))
        return [r[0] for r in rows]

    def delete_doc(self, collection: str, name: str) -> bool:
        with self._transaction() as conn:
            return conn.execute("DELETE FROM docs WHERE collection=? AND name=?", (collection, name)).rowcount > 0

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None
