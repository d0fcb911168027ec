import subprocess
from pathlib import Path

import pytest

SCENES = Path(__file__).parent / "scenes"


@pytest.fixture(scope="session")
def scenes_dir() -> Path:
    return SCENES


def pytest_addoption(parser):
    parser.addoption("--fuzz-seeds", type=int, default=0, metavar="N",
                     help="tests/tracer/test_fuzz.py: check random scenes of seeds 0..N-1 instead of the fixed set")


@pytest.fixture
def full_disk(tmp_path):
    """A folder on a 64 KiB tmpfs holding a small valid image ``previous.png`` and filled to the last few
    KiB: the next image written there runs out of space. Needs root (mount); skipped elsewhere."""
    folder = tmp_path / "full"
    folder.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
                      capture_output=True).returncode != 0:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        from PIL import Image
        Image.new("RGB", (4, 4), (200, 20, 20)).save(folder / "previous.png")
        with open(folder / "filler", "wb", buffering=0) as filler:
            try:
                while True:
                    filler.write(b"\0" * 1024)
            except OSError:   # full: free a little, less than any render needs
                pass
        with open(folder / "filler", "r+b") as filler:
            filler.truncate(max(filler.seek(0, 2) - 8 * 1024, 0))
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)
