"""Shared fixtures: a SecantusDB wire-protocol server, the shared data directory, a temp store,
a headless browser."""

from __future__ import annotations

import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from memories.store import open_store
from memories.store.base import Store
from tests.ci_shared import pytest_runtest_makereport, pytest_sessionstart  # noqa: F401 - hooks
from tests.processes import free_port, stop_process

SECANTUS_READY_SECONDS = 20.0


@dataclass(frozen=True)
class MongoServer:
    """A running MongoDB-protocol server; `url(db)` names a database on it."""

    base: str  # mongodb://host:port (no path, no options)
    options: str = ""  # "?..." query string kept from a given URI

    def url(self, database: str) -> str:
        return f"{self.base}/{database}{self.options}"


def fresh_database_name(prefix: str = "rmtest") -> str:
    return f"{prefix}_{uuid.uuid4().hex[:12]}"


def store_url(request: pytest.FixtureRequest, backend: str, directory: Path) -> str:
    """Where a test's own store lives: `directory/store` for "sqlite", else a fresh database on
    the session's SecantusDB server (so a test parametrised over both backends opens either)."""
    if backend == "sqlite":
        return str(directory / "store")
    server: MongoServer = request.getfixturevalue("secantus_server")
    return server.url(fresh_database_name())


def split_mongo_uri(uri: str) -> MongoServer:
    """`mongodb://h:p/db?opts` -> base `mongodb://h:p` and `?opts`, so tests can pick the db."""
    scheme, _, rest = uri.partition("://")
    rest, q, opts = rest.partition("?")
    hosts = rest.split("/", 1)[0]
    return MongoServer(f"{scheme}://{hosts}", f"?{opts}" if q else "")


def wait_for_ping(url: str, proc: subprocess.Popen | None, seconds: float) -> None:
    """Poll `ping` until the server answers; fail early if the process died."""
    import pymongo

    deadline = time.monotonic() + seconds
    while True:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"secantusd-py exited with code {proc.returncode}")
        client: pymongo.MongoClient = pymongo.MongoClient(url, serverSelectionTimeoutMS=300, connectTimeoutMS=300)
        try:
            client.admin.command("ping")
            return
        except pymongo.errors.PyMongoError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
        finally:
            client.close()


def secantus_command(port: int, storage: Path, config: Path, *, standalone: bool = True) -> list[str]:
    """`--config` on an empty file keeps the server from picking up a stray secantusd.toml.
    Without `standalone` the server says it is the primary of a one-node replica set `secantus`
    (the topology in which pymongo sends read preferences)."""
    exe = Path(sys.executable).with_name("secantusd-py")
    command = [
        str(exe),
        "--config",
        str(config),
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--storage-path",
        str(storage),
        "--log-level",
        "WARNING",
    ]
    return command + ["--standalone"] if standalone else command


@contextmanager
def secantus(root: Path, *, standalone: bool = True) -> Iterator[MongoServer]:
    """A SecantusDB server (test-only stand-in for mongod) on a free loopback port, data in `root`."""
    if not Path(sys.executable).with_name("secantusd-py").exists():
        pytest.fail("secantusd-py not installed: SecantusDB is a dev dependency (`make install`)", pytrace=False)
    config = root / "secantusd.toml"
    config.write_text("")
    port = free_port()
    log = (root / "server.log").open("wb")
    command = secantus_command(port, root / "data", config, standalone=standalone)
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    server = MongoServer(f"mongodb://127.0.0.1:{port}", "" if standalone else "?replicaSet=secantus")
    try:
        wait_for_ping(server.url("admin"), proc, SECANTUS_READY_SECONDS)
        yield server
    finally:
        stop_process(proc, grace=5.0)
        log.close()


@pytest.fixture(scope="session")
def secantus_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[MongoServer]:
    """A standalone SecantusDB server for the session."""
    with secantus(tmp_path_factory.mktemp("secantus")) as server:
        yield server


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Data shared between checkouts (large samples, recordings), beside the repository."""
    return Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """A headless Chromium per test module (`tests.browser`); the browser tests skip without one."""
    from tests.browser import chromium

    with chromium() as b:
        yield b


@pytest.fixture()
def tmp_store(tmp_path: Path) -> Iterator[Store]:
    """An embedded store in a fresh temporary directory."""
    store = open_store(str(tmp_path / "store"))
    try:
        yield store
    finally:
        store.close()
