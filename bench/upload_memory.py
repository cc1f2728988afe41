"""Peak server memory per upload: `.npz` bombs and honest arrays, against a real `robomemory serve`.

The server's peak resident set (`VmHWM` in `/proc/PID/status`) is reset before each request
(`/proc/PID/clear_refs` = 5) and read after it; growth = peak - resident set before. Cases:

* `zeros`: a 1 MB `.npz` part declaring a 1 GiB float array of zeros (within
  `ROBOMEMORY_MAX_NPZ_BYTES`, 1000 times its size): status, growth; `/health` is polled the
  whole time and its slowest answer reported.
* `eight`: eight such uploads at once: every status, growth, the server still alive.
* `honest`: pose arrays of N samples as `np.savez` (stored) and `np.savez_compressed`
  (deflated): growth per uploaded byte and per decoded byte — the multiple the README states.

    python bench/upload_memory.py --quick      # one honest size (about 30 s)

Ends with one line of `key=value` figures (MB, ratios, seconds of the slowest /health).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path[0] = str(Path(__file__).resolve().parents[1])

import httpx  # noqa: E402
import numpy as np  # noqa: E402
import psutil  # noqa: E402

from tests.factories import zeros_npz  # noqa: E402
from tests.processes import running_service  # noqa: E402

BIN = Path(sys.executable).parent
MiB = 1 << 20


def poses_npz(n: int, compressed: bool) -> bytes:
    rng = np.random.default_rng(n)
    t = np.linspace(0.0, n / 100.0, n)
    position = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    q = rng.normal(0, 1, (n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **{"p/t": t, "p/position": position, "p/orientation": q})
    return buf.getvalue()


def upload(part: bytes, memory_id: str, n: int) -> dict:
    doc = {
        "format": "robomemory/1",
        "memory": {
            "id": memory_id,
            "name": memory_id,
            "start": 0.0,
            "end": max(1.0, n / 100.0),
            "time_origin": "episode",
        },
        "poses": [{"frame": "base", "parent": "map", "npz": "p"}],
    }
    return {"memory": ("memory.json", json.dumps(doc), "application/json"), "a.npz": ("a.npz", part)}


class Server:
    def __init__(self, pid: int) -> None:
        self.pid = pid

    def _kb(self, field: str) -> int:
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            if line.startswith(field):
                return int(line.split()[1])
        raise LookupError(field)

    def growth_mb(self, run) -> tuple[float, object]:  # noqa: ANN001
        Path(f"/proc/{self.pid}/clear_refs").write_text("5")
        before = self._kb("VmRSS:")
        out = run()
        return max(0, self._kb("VmHWM:") - before) / 1024, out


class Health(threading.Thread):
    """Polls /health while a case runs; the slowest answer and any failure."""

    def __init__(self, base: str) -> None:
        super().__init__(daemon=True)
        self.base, self.slowest, self.failures, self.stop = base, 0.0, 0, threading.Event()

    def run(self) -> None:
        with httpx.Client(timeout=60) as c:
            while not self.stop.is_set():
                t = time.monotonic()
                try:
                    ok = c.get(f"{self.base}/health").status_code == 200
                except httpx.HTTPError:
                    ok = False
                self.failures += not ok
                self.slowest = max(self.slowest, time.monotonic() - t)
                time.sleep(0.05)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one honest size")
    args = parser.parse_args()
    sizes = [400_000] if args.quick else [250_000, 1_000_000, 2_000_000]
    bomb = zeros_npz(2**27)
    figures: dict[str, object] = {"zeros_upload_mb": round(len(bomb) / MiB, 2)}
    with tempfile.TemporaryDirectory() as tmp:
        # this checkout's code, whatever the shared virtualenv has installed
        env = {**os.environ, "ROBOMEMORY_STORE": str(Path(tmp) / "store"), "PYTHONPATH": sys.path[0]}
        with running_service([str(BIN / "robomemory"), "serve"], env) as (base, _):
            (proc,) = [p for p in psutil.Process().children(recursive=True) if "serve" in " ".join(p.cmdline())]
            server = Server(proc.pid)
            client = httpx.Client(base_url=base, timeout=600)
            health = Health(base)
            health.start()
            grew, r = server.growth_mb(lambda: client.post("/memories", files=upload(bomb, "zeros", 1)))
            figures.update(zeros_status=r.status_code, zeros_growth_mb=round(grew))

            def eight() -> list[int]:
                out: list[int] = []
                threads = [
                    threading.Thread(
                        target=lambda: out.append(client.post("/memories", files=upload(bomb, "z", 1)).status_code)
                    )
                    for _ in range(8)
                ]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                return out

            grew, statuses = server.growth_mb(eight)
            figures.update(eight_statuses="/".join(map(str, sorted(statuses))), eight_growth_mb=round(grew))
            for n in sizes:
                for compressed in (False, True):
                    part = poses_npz(n, compressed)
                    decoded = n * 8 * 8
                    key = f"{'deflated' if compressed else 'stored'}_{n}"
                    mid = f"honest-{key}"
                    files = upload(part, mid, n)
                    grew, r = server.growth_mb(lambda files=files: client.post("/memories", files=files))
                    assert r.status_code == 201, r.text
                    figures[f"{key}_upload_mb"] = round(len(part) / MiB, 1)
                    figures[f"{key}_growth_mb"] = round(grew)
                    figures[f"{key}_growth_per_decoded"] = round(grew * MiB / decoded, 2)
            health.stop.set()
            health.join()
            figures.update(
                health_failures=health.failures,
                health_slowest_s=round(health.slowest, 2),
                server_alive=proc.is_running(),
            )
    print(" ".join(f"{k}={v}" for k, v in figures.items()))


if __name__ == "__main__":
    main()
