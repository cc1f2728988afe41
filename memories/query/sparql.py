"""Read-only SPARQL 1.1 (SELECT, ASK) over one memory's knowledge graph, with a time limit.

The graph is the TBox (`ontology.loader.tbox_graph`) plus the memory's asserted and derived
individuals (`memories.abox.rdf.memory_graph`), loaded into a pyoxigraph `Store`.

Why a worker process: pyoxigraph evaluates a query in native code that a Python thread cannot
interrupt, so a runaway query would hold a thread (and a core) for ever. Each `SparqlWorker` is
one child process that keeps its loaded stores (an LRU keyed by the memory's stored version) and
answers queries over a socket pair; when a query overruns the time limit the parent kills the
child and the next query starts a fresh one (which reloads the stores it needs). A `SparqlPool` of
a few workers lets queries run side by side. Children are fresh interpreters started with
`subprocess` (never `fork`: the service is multi-threaded; not `multiprocessing`'s spawn either,
which re-imports the caller's `__main__`).

Queries are screened in the worker, before oxigraph sees them, on rdflib's parse of the query
and its algebra (`memories.query.sparql_screen`, never on the text): only SELECT and ASK are
accepted (an UPDATE, CONSTRUCT or DESCRIBE is a `SparqlRefused`), and so that a query stays
inside its memory's graph, `SERVICE` is refused anywhere in the query, as is any IRI outside the
`http`, `https`, `urn`, `tag` and `mailto` schemes (`file:` above all); a query nested too
deeply is refused before it is parsed. Whatever slips past the screen still cannot reach the
network: each worker shuts itself off it at start (`memories.query.sandbox`). Syntax errors come
back from the parsers as `SparqlSyntaxError`.

A worker never dies on a query: whatever evaluating or serialising one raises (a panic in the
native code included) is sent back as an error, and the worker serves the next. Results are in
the SPARQL 1.1 JSON results format, at most `max_rows` solutions (more is a `SparqlTooLarge`).
"""

from __future__ import annotations

import queue as _queue
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache, partial
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from core.lru import Lru

#: prefixes every query may use without declaring them (a query's own PREFIX wins)
PREFIXES = {
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "rdfs": "http://www.w3.org/2000/01/rdf-schema#",
    "owl": "http://www.w3.org/2002/07/owl#",
    "xsd": "http://www.w3.org/2001/XMLSchema#",
    "fe": "https://robomemory.org/ontology/force-events#",
    "dul": "http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#",
    "soma": "http://www.ease-crc.org/ont/SOMA.owl#",
    "knowrob": "http://knowrob.org/kb/knowrob.owl#",
    "rel": "https://robomemory.org/relations#",
}
#: solutions an answer holds unless the caller says otherwise
MAX_ROWS = 100_000
#: loaded stores one worker keeps
STORES_PER_WORKER = 8
#: seconds a worker may take to load one memory's graph (loading is not the query's time)
LOAD_TIMEOUT = 120.0
#: seconds a new child may take to start (interpreter + pyoxigraph import)
START_TIMEOUT = 60.0
#: stack of the thread that parses and evaluates queries in a worker, bytes
WORKER_STACK = 256 * 1024 * 1024


class SparqlError(Exception):
    """Base of the refusals; `detail` is for the client."""

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class SparqlRefused(SparqlError):
    """Not a read-only SELECT/ASK query."""


class SparqlSyntaxError(SparqlError):
    """oxigraph could not parse the query."""


class SparqlTooLarge(SparqlError):
    """More solutions than the caller accepts."""


class SparqlBusy(SparqlError):
    """Every worker is busy and the queue in front of them is full (or the wait for a worker
    outlasted the query's own time limit): try again in `retry_after` seconds."""

    def __init__(self, detail: str, retry_after: float):
        super().__init__(detail)
        self.retry_after = retry_after


class SparqlTimeout(SparqlError):
    def __init__(self, seconds: float):
        super().__init__(f"the query ran longer than {seconds:g} s and was stopped")
        self.seconds = seconds


# ------------------------------------------------------------------------------ screening
def screen(text: str, prefixes: dict[str, str] | None = None) -> str:
    """The form (SELECT or ASK) of an acceptable query, else `SparqlRefused` (or
    `SparqlSyntaxError`): `memories.query.sparql_screen` on rdflib's parse and algebra."""
    from memories.query import sparql_screen

    try:
        return sparql_screen.screen(text, PREFIXES if prefixes is None else prefixes)
    except sparql_screen.ScreenError as exc:
        raise ERRORS[exc.kind](exc.detail) from None


# ------------------------------------------------------------------------------ the graph
@cache
def tbox_ntriples() -> bytes:
    from ontology.loader import tbox_graph

    return tbox_graph().serialize(format="nt", encoding="utf-8")


def graph_ntriples(store: Any, memory_id: str) -> bytes:
    """TBox + asserted + derived individuals of a stored memory, as N-Triples (two serialisations
    concatenated: N-Triples is line-based, and merging rdflib graphs first costs more than both)."""
    from memories.abox.rdf import memory_graph
    from memories.query.relations_rdf import relation_schema

    abox = memory_graph(*store.memory_and_derived(memory_id))
    schema = relation_schema().serialize(format="nt", encoding="utf-8")
    return tbox_ntriples() + b"\n" + schema + b"\n" + abox.serialize(format="nt", encoding="utf-8")


def memory_prefixes(memory_id: str) -> dict[str, str]:
    """The default prefixes plus `mem:` for the memory's own individuals."""
    from memories.abox.rdf import memory_namespace

    return {**PREFIXES, "mem": str(memory_namespace(memory_id))}


# ------------------------------------------------------------------------------ the child
def term_json(term: Any) -> dict[str, Any]:
    """One RDF term in the SPARQL 1.1 JSON results format."""
    import pyoxigraph as ox

    if isinstance(term, ox.NamedNode):
        return {"type": "uri", "value": term.value}
    if isinstance(term, ox.BlankNode):
        return {"type": "bnode", "value": term.value}
    if isinstance(term, ox.Literal):
        out: dict[str, Any] = {"type": "literal", "value": term.value}
        if term.language:
            out["xml:lang"] = term.language
        elif term.datatype.value != XSD_STRING:
            out["datatype"] = term.datatype.value
        return out
    if isinstance(term, ox.Triple):
        parts = zip(("subject", "predicate", "object"), (term.subject, term.predicate, term.object), strict=True)
        return {"type": "triple", "value": {k: term_json(v) for k, v in parts}}
    raise SparqlError(f"cannot represent {type(term).__name__} in SPARQL JSON results")


XSD_STRING = "http://www.w3.org/2001/XMLSchema#string"


def evaluate(ox_store: Any, text: str, prefixes: dict[str, str], max_rows: int = MAX_ROWS) -> dict[str, Any]:
    """Run one query on a pyoxigraph store; the SPARQL JSON results as a dict (solutions are
    converted one by one and counted, so an answer beyond `max_rows` stops early)."""
    import pyoxigraph as ox

    try:
        result = ox_store.query(text, prefixes=prefixes)
    except SyntaxError as exc:
        raise SparqlSyntaxError(str(exc)) from None
    if isinstance(result, ox.QueryTriples):
        raise SparqlRefused("CONSTRUCT and DESCRIBE queries are not supported; use SELECT or ASK")
    if isinstance(result, ox.QueryBoolean):
        return {"head": {}, "boolean": bool(result)}
    names = [v.value for v in result.variables]
    bindings = []
    for solution in result:
        if len(bindings) >= max_rows:
            raise SparqlTooLarge(f"the query has more than {max_rows} solutions; add a LIMIT (ROBOMEMORY_MAX_ROWS)")
        row = {}
        for name in names:
            term = solution[name]
            if term is not None:
                row[name] = term_json(term)
        bindings.append(row)
    return {"head": {"vars": names}, "results": {"bindings": bindings}}


def answer(stores: Lru[Hashable, Any], msg: tuple) -> tuple:
    """The reply to one message; never raises (a worker must outlive any query)."""
    import pyoxigraph as ox

    try:
        if msg[0] == "load":
            _, key, data = msg
            st = ox.Store()
            st.bulk_load(data, format=ox.RdfFormat.N_TRIPLES)
            stores.put(key, st)
            return ("ok", len(st))
        _, key, text, prefixes, max_rows = msg
        screen(text, prefixes)
        loaded = stores.get(key)
        if loaded is None:
            return ("need",)
        return ("ok", evaluate(loaded, text, prefixes, max_rows))
    except SparqlError as exc:
        return ("error", type(exc).__name__, exc.detail)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - pyoxigraph's PanicException is a BaseException
        return ("error", "SparqlError", f"the query failed: {type(exc).__name__}: {exc}")


def serve(conn: Connection, capacity: int = STORES_PER_WORKER) -> None:
    """The worker's loop: ("load", key, data) and ("query", key, text, prefixes) messages."""
    stores: Lru[Hashable, Any] = Lru(capacity)
    conn.send(("ready",))
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        reply = answer(stores, msg)
        try:
            conn.send(reply)
        except (ValueError, TypeError, OverflowError) as exc:  # a reply that cannot be sent
            conn.send(("error", "SparqlError", f"the answer cannot be sent: {exc}"))


def child_main(fd: int) -> None:
    """Entry point of a worker interpreter: import what queries need, shut the process off the
    network (`memories.query.sandbox`; a worker that cannot does not serve), then serve on the
    inherited socket `fd` in a thread with room for the parsers' recursion."""
    import pyoxigraph  # noqa: F401 - imported before the sandbox closes
    from rdflib.plugins.sparql import algebra, parser  # noqa: F401

    from memories.query import sandbox, sparql_screen

    conn = Connection(fd)
    try:
        sandbox.confine()
    except sandbox.SandboxUnavailable as exc:
        conn.send(("unconfined", str(exc)))
        return
    sys.setrecursionlimit(sparql_screen.RECURSION_LIMIT)
    threading.stack_size(WORKER_STACK)
    worker = threading.Thread(target=serve, args=(conn,), name="sparql-worker")
    worker.start()
    worker.join()


ERRORS: dict[str, type[SparqlError]] = {
    "SparqlSyntaxError": SparqlSyntaxError,
    "SparqlRefused": SparqlRefused,
    "SparqlTooLarge": SparqlTooLarge,
}


# ------------------------------------------------------------------------------ the parent
class SparqlWorker:
    """One child process, started on first use and replaced after a timeout or a crash."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._lock = threading.Lock()

    def _spawn(self) -> Connection:
        ours, theirs = socket.socketpair()
        root = str(Path(__file__).resolve().parents[2])
        code = (
            f"import sys; sys.path.insert(0, {root!r}); "
            f"from memories.query.sparql import child_main; child_main({theirs.fileno()})"
        )
        self._proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=[theirs.fileno()])
        theirs.close()
        conn = Connection(ours.detach())
        try:
            hello = conn.recv() if conn.poll(START_TIMEOUT) else ("silent",)
        except (EOFError, OSError):
            hello = ("died",)
        if hello != ("ready",):
            self._conn = conn
            self.stop()
            why = f": it cannot shut itself off the network ({hello[1]})" if hello[0] == "unconfined" else ""
            raise SparqlError(f"the SPARQL worker did not start{why}")
        return conn

    def _ensure(self) -> Connection:
        if self._proc is None or self._proc.poll() is not None or self._conn is None:
            self.stop()
            self._conn = self._spawn()
        return self._conn

    def _ask(self, msg: tuple, timeout: float) -> tuple:
        conn = self._ensure()
        conn.send(msg)
        try:
            ready = conn.poll(timeout)
        except (EOFError, OSError):
            ready = False
        if not ready:
            self.stop()
            raise SparqlTimeout(timeout)
        try:
            return conn.recv()
        except EOFError:
            self.stop()
            raise SparqlError("the SPARQL worker died while answering; try again") from None

    def query(self, ask: Ask) -> dict[str, Any]:
        """Answer `ask.text` on the graph `ask.key`; `ask.load()` supplies the graph when the
        child lacks it."""
        with self._lock:
            reply = self._ask(ask.message(), ask.timeout)
            if reply[0] == "need":
                loaded = self._ask(("load", ask.key, ask.load()), max(ask.timeout, LOAD_TIMEOUT))
                if loaded[0] == "error":
                    raise SparqlError(loaded[2])
                reply = self._ask(ask.message(), ask.timeout)
        if reply[0] == "error":
            raise ERRORS.get(reply[1], SparqlError)(reply[2])
        result: dict[str, Any] = reply[1]
        return result

    def stop(self) -> None:
        """Kill the child (the only way to stop a running oxigraph query)."""
        proc, self._proc = self._proc, None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(5.0)

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid


@dataclass(frozen=True)
class Ask:
    """One query for a worker: the graph `key` (a memory's stored version), `load()` giving
    that graph's N-Triples when the worker lacks it, and the query with its bounds."""

    key: Hashable
    load: Callable[[], bytes]
    text: str
    prefixes: dict[str, str]
    timeout: float
    max_rows: int = MAX_ROWS

    def message(self) -> tuple[str, Hashable, str, dict[str, str], int]:
        return ("query", self.key, self.text, self.prefixes, self.max_rows)


class SparqlPool:
    """A few workers and a bounded queue in front of them: at most `size + queue` queries are
    admitted at once (`admitted`; one more is a `SparqlBusy`), and an admitted query waits for a
    free worker no longer than its own time limit. So waiting is bounded like running, and the
    callers of a saturated pool never pile up on the threads that serve every other route."""

    def __init__(self, size: int = 2, queue: int = 8):
        self.workers = [SparqlWorker() for _ in range(size)]
        self.capacity = size + queue
        self._free: _queue.Queue[SparqlWorker] = _queue.Queue()
        for w in self.workers:
            self._free.put(w)
        self._admitted = 0
        self._count_lock = threading.Lock()

    @property
    def admitted_now(self) -> int:
        return self._admitted

    @contextmanager
    def admitted(self, retry_after: float) -> Iterator[None]:
        """One place among the `capacity` queries the pool takes at once, else `SparqlBusy`."""
        with self._count_lock:
            if self._admitted >= self.capacity:
                detail = f"{self._admitted} SPARQL queries are running or waiting, the most this server takes"
                raise SparqlBusy(f"{detail} (ROBOMEMORY_SPARQL_WORKERS, ROBOMEMORY_SPARQL_QUEUE)", retry_after)
            self._admitted += 1
        try:
            yield
        finally:
            with self._count_lock:
                self._admitted -= 1

    @contextmanager
    def worker(self, wait: float | None = None) -> Iterator[SparqlWorker]:
        try:
            w = self._free.get(timeout=wait)
        except _queue.Empty:
            raise SparqlBusy(f"no SPARQL worker was free within {wait:g} s", wait or 1.0) from None
        try:
            yield w
        finally:
            self._free.put(w)

    def query(self, ask: Ask) -> dict[str, Any]:
        with self.worker(ask.timeout) as w:
            return w.query(ask)

    def close(self) -> None:
        for w in self.workers:
            w.stop()


def run(
    pool: SparqlPool, store: Any, memory_id: str, key: Hashable, text: str, timeout: float, max_rows: int = MAX_ROWS
) -> dict[str, Any]:
    """Answer one query over a stored memory's graph (`key`: its stored version); the worker
    screens it first."""
    load = partial(graph_ntriples, store, memory_id)
    return pool.query(Ask(key, load, text, memory_prefixes(memory_id), timeout, max_rows))
