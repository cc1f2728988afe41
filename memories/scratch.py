"""Scratch directories of imports and uploads, named so that a later start removes a killed one's.

A process killed mid-import (kill -9, OOM) runs no cleanup: its unpacked archive or spooled bag
stays in the temp directory for good. So every scratch directory is named
`robomemory-<kind>-<pid>-<random>`: `sweep()` (run when the service or the CLI starts) removes
those whose owner process is gone, and never one of a live process. A reused pid keeps its
predecessor's leftovers until that process is gone too.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger(__name__)
PREFIX = "robomemory-"
#: `robomemory-<kind>-<pid>-<random>`: what `sweep` may remove
NAME = re.compile(r"^robomemory-(?P<kind>[a-z]+)-(?P<pid>\d+)-[A-Za-z0-9_]+$")


@contextmanager
def scratch_dir(kind: str) -> Iterator[str]:
    """A temporary directory of this process, removed on exit (and by `sweep` after a kill)."""
    with tempfile.TemporaryDirectory(prefix=f"{PREFIX}{kind}-{os.getpid()}-") as tmp:
        yield tmp


def alive(pid: int) -> bool:
    """Whether process `pid` exists (one of another user counts as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep(root: str | Path | None = None) -> list[Path]:
    """Remove the scratch directories (and files) below `root` (default: the temp directory)
    whose owner process is gone; returns what was removed."""
    base = Path(root if root is not None else tempfile.gettempdir())
    removed = []
    try:
        entries = list(base.iterdir())
    except OSError:
        return []
    for entry in entries:
        match = NAME.match(entry.name)
        if match is None or alive(int(match["pid"])):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except OSError:
            log.warning("cannot remove stale scratch %s", entry, exc_info=True)
            continue
        removed.append(entry)
    if removed:
        log.info("removed %d scratch directories of killed imports", len(removed))
    return removed
