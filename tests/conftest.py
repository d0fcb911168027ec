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
def tmpfs(tmp_path):
    """A folder on a fresh 64 KiB tmpfs (root only: mount; skipped elsewhere), unmounted afterwards."""
    folder = tmp_path / "tmpfs"
    folder.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
                      capture_output=True).returncode != 0:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        yield folder
    finally:
        subprocess.run(["chattr", "-R", "-i", str(folder)], capture_output=True)
        subprocess.run(["umount", str(folder)], check=True)


@pytest.fixture
def full_disk(tmpfs):
    """The tmpfs holding a small valid image ``previous.png`` and filled to the last few KiB: the next
    image written there runs out of space."""
    from PIL import Image
    Image.new("RGB", (4, 4), (200, 20, 20)).save(tmpfs / "previous.png")
    with open(tmpfs / "filler", "wb", buffering=0) as filler:
        try:
            while True:
                filler.write(b"\0" * 1024)
        except OSError:   # full: free a little, less than any render needs
            pass
    with open(tmpfs / "filler", "r+b") as filler:
        filler.truncate(max(filler.seek(0, 2) - 8 * 1024, 0))
    return tmpfs


@pytest.fixture
def unwritable_outputs(tmpfs):
    """Outputs that permission bits call writable for root: an immutable file, a file and a folder on a
    read-only mount."""
    (tmpfs / "immutable.png").write_bytes(b"")
    if subprocess.run(["chattr", "+i", str(tmpfs / "immutable.png")], capture_output=True).returncode != 0:
        pytest.skip("this kernel's tmpfs has no immutable files")
    (tmpfs / "sub").mkdir()
    readonly = tmpfs.parent / "readonly"
    readonly.mkdir()
    subprocess.run(["mount", "--bind", "-o", "ro", str(tmpfs / "sub"), str(readonly)], check=True)
    try:
        yield [tmpfs / "immutable.png", readonly / "new.png"]
    finally:
        subprocess.run(["umount", str(readonly)], check=True)
