from pathlib import Path

import pytest

SCENES = Path(__file__).parent / "scenes"


@pytest.fixture(scope="session")
def scenes_dir() -> Path:
    return SCENES
