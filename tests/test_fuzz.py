"""A short fuzz run of each importer (JSON, KnowRob OWL, `.npz`, compressed bags, zipped/tarred bag
folders): refusals only, never a crash.
`bench/fuzz.py --minutes 10` is the long run."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings

from tests.fuzz_targets import TARGETS, inputs

EXAMPLES = {"json": 80, "owl": 40, "npz": 80, "bag": 40, "archive": 30}


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_importer_refuses_or_accepts_never_crashes(name: str) -> None:
    target, _ = TARGETS[name]

    @settings(
        max_examples=EXAMPLES[name],
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(inputs(name))
    def run(data: bytes) -> None:
        target(data)

    run()


def test_seeds_are_valid() -> None:
    """The seeds must reach the deep end: each is accepted as it is."""
    from memories.npz import read_npz
    from memories.validation import loads, parse_memory
    from service import pipeline
    from tests.fuzz_targets import LIMITS, NPZ_BUDGET, NPZ_DOC, OWL_SEED, json_seed, npz_seed

    assert parse_memory(loads(json_seed())).id == "fuzz"
    assert pipeline.imported("knowrob-owl", {"log.owl": OWL_SEED}, limits=LIMITS).doc["actions"]
    assert parse_memory(dict(NPZ_DOC), read_npz(npz_seed(), "a.npz", NPZ_BUDGET)).poses


def test_bag_and_archive_seeds_import_and_bombs_are_refused() -> None:
    """Each valid compressed seed imports whole; each bomb is a 413 within `BAG_LIMITS`."""
    from memories.validation import TooLarge
    from tests.fuzz_targets import BAG_LIMITS, archive_seeds, bag_seeds

    for name, data in {**bag_seeds(), **archive_seeds()}.items():
        if name.startswith("bomb-"):
            with pytest.raises(TooLarge):
                pipeline_import(data, BAG_LIMITS)
        else:
            assert pipeline_import(data, BAG_LIMITS).poses, name


def pipeline_import(data: bytes, limits):  # noqa: ANN001, ANN201
    from service import pipeline

    return pipeline.imported("rosbag", {"upload": data}, limits=limits)
