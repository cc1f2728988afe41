"""Fuzz the importers (JSON v1, KnowRob OWL, `.npz`, compressed ROS bags with bz2/lz4/zstd
chunks, zipped and tarred bag folders) for a while: any exception other than a refusal
(`InvalidMemory`, a 4xx) is a crash, printed with its input and counted. The bag and archive
targets mutate valid seeds and bombs alike; each input's peak memory (resident set growth over
the process's peak before it, from `/proc/self/status` VmHWM reset through
`/proc/self/clear_refs`) is measured, and the largest per target reported.

    python bench/fuzz.py --minutes 10      # the long run (each target gets a fifth)
    python bench/fuzz.py --quick           # 30 s of fuzzing, seeds built first: under a minute

Ends with one line: `examples_json=… … peak_rss_mb_bag=… … crashes=… seconds=…`.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

# the repository in place of bench/ on the path: bench/http.py would shadow the standard library's http
sys.path[0] = str(Path(__file__).resolve().parents[1])

from collections.abc import Callable  # noqa: E402

from hypothesis import HealthCheck, given, settings  # noqa: E402
from rich.progress import Progress  # noqa: E402

from tests.fuzz_targets import TARGETS, inputs  # noqa: E402

ROUND = 25  # examples per hypothesis run (the clock is read between runs); each starts from a fresh seed
STATUS = Path("/proc/self/status")
CLEAR_REFS = Path("/proc/self/clear_refs")


def _kb(field: str) -> int:
    for line in STATUS.read_text().splitlines():
        if line.startswith(field):
            return int(line.split()[1])
    return 0


def peak_growth_kb(run: Callable[[], None]) -> int | None:
    """`run()`, and how far the resident set rose above where it stood (None: not measurable here)."""
    try:
        CLEAR_REFS.write_text("5")  # the peak (VmHWM) starts again from the current RSS
    except OSError:
        run()
        return None
    before = _kb("VmRSS:")
    run()
    return max(0, _kb("VmHWM:") - before)


def fuzz(name: str, seconds: float, progress: Progress) -> tuple[int, list[str], int | None]:
    target, _ = TARGETS[name]
    count = 0
    crashes: list[str] = []
    peak: int | None = None
    task = progress.add_task(f"fuzz {name}", total=seconds)
    started = time.monotonic()

    def one(data: bytes) -> None:
        try:
            target(data)
        except Exception:  # noqa: BLE001 - what the fuzzer is looking for
            crashes.append(f"{name}: {data[:200]!r}\n{traceback.format_exc()}")

    def check(data: bytes) -> None:
        nonlocal count, peak
        if time.monotonic() - started >= seconds:
            return  # time is up: the rest of this round passes through
        count += 1
        grew = peak_growth_kb(lambda: one(data))
        if grew is not None:
            peak = grew if peak is None else max(peak, grew)

    while time.monotonic() - started < seconds:
        run = settings(
            max_examples=ROUND, deadline=None, database=None, derandomize=False, suppress_health_check=list(HealthCheck)
        )(given(inputs(name))(check))
        run()
        progress.update(task, completed=min(seconds, time.monotonic() - started))
    return count, crashes, peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=3.0, help="total fuzzing time")
    parser.add_argument("--quick", action="store_true", help="30 s of fuzzing (under a minute with the seeds)")
    args = parser.parse_args()
    total = 30.0 if args.quick else args.minutes * 60
    started = time.monotonic()
    for name in TARGETS:  # seeds (bombs included) are built first
        inputs(name)
    counts, peaks, crashes = {}, {}, []
    with Progress() as progress:
        for name in TARGETS:
            counts[name], found, peaks[name] = fuzz(name, total / len(TARGETS), progress)
            crashes += found
    for crash in crashes[:20]:
        print(crash, file=sys.stderr)
    figures = " ".join(f"examples_{k}={v}" for k, v in counts.items())
    memory = " ".join(f"peak_rss_mb_{k}={'na' if v is None else f'{v / 1024:.0f}'}" for k, v in peaks.items())
    print(f"{figures} {memory} crashes={len(crashes)} seconds={time.monotonic() - started:.0f}")
    sys.exit(1 if crashes else 0)


if __name__ == "__main__":
    main()
