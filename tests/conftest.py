from pathlib import Path

import pytest

SCENES = Path(__file__).parent / "scenes"


@pytest.fixture(scope="session")
def scenes_dir() -> Path:
    return SCENES


def pytest_addoption(parser):
    parser.addoption("--fuzz-seeds", type=int, default=0, metavar="N",
                     help="tests/tracer/test_fuzz.py: check random scenes of seeds 0..N-1 instead of the fixed set")
