import sys
from pathlib import Path

import pytest

pytest.importorskip("bpy", reason="the add-on tests need the bpy module (pip install bpy==5.0.1)")

sys.path.insert(0, str(Path(__file__).resolve().parent))

import blender_util  # noqa: E402


@pytest.fixture(autouse=True)
def _registered():
    blender_util.ensure_registered()
    yield


@pytest.fixture(autouse=True, scope="session")
def _unregistered_at_exit():
    """bpy 4.2 crashes and 4.5 deadlocks at exit while classes are registered: the session unregisters."""
    yield
    blender_util.ensure_unregistered()
