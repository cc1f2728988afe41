"""Every benchmark runs as `python bench/X.py` (how `make bench` calls it): its imports resolve
with bench/ first on sys.path, it takes `--quick`, and no bench file is named like a module of
the standard library or an installed distribution (bench/ first on the path would shadow it)."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHES = sorted((ROOT / "bench").glob("*.py"))


def test_there_are_benches():
    assert len(BENCHES) >= 10


@pytest.mark.parametrize("name", sorted({p.stem for p in BENCHES}))
def test_no_bench_shadows_a_module(name):
    assert name not in sys.stdlib_module_names, f"bench/{name}.py shadows the standard library's {name}"
    assert name not in packages_distributions(), f"bench/{name}.py shadows the installed package {name}"


@pytest.mark.parametrize("script", BENCHES, ids=lambda p: p.name)
def test_bench_runs_as_a_script_and_takes_quick(script):
    """`--help` runs every import of the script (argparse comes after them) and the parser."""
    done = subprocess.run(
        [sys.executable, str(script), "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "--quick" in done.stdout
