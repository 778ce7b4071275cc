"""A full disk while Render writes its store: one clear `StoreError`, no half store, the temporary removed, and after
space is freed the re-run resumes to the clean bytes. The disk fills two ways: a small tmpfs (needs `mount`, so root;
skipped elsewhere), and everywhere a fault injected into zarr's local writes and the runner's work-area chunk writes
that raises ENOSPC once a byte budget is spent (the objects finished before it are kept, so the re-run resumes)."""

from __future__ import annotations

import errno
import os
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import zarr.storage._local as zarr_local
from shared_fixtures import build
from store_helpers import chunk_checksums

import stores
from tasks import item_blocks


@dataclass
class FullDisk:
    root: Path
    fill: Callable[[int], None]
    """From now on writing runs out of space after about this many more bytes."""
    free: Callable[[], None]
    """Make room again."""


@pytest.fixture(params=["tmpfs", "injected"])
def full_disk(request: pytest.FixtureRequest, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[FullDisk]:
    if request.param == "tmpfs":
        mnt = tmp_path / "small"
        mnt.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64m", "tmpfs", str(mnt)], capture_output=True,
                           text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip()}); the injected variant runs instead")
        ballast = mnt / "ballast"

        def fill(n: int) -> None:  # leave `n` bytes free
            st = os.statvfs(mnt)
            with ballast.open("wb") as f:
                os.posix_fallocate(f.fileno(), 0, st.f_bavail * st.f_frsize - n)

        try:
            yield FullDisk(mnt, fill, lambda: ballast.unlink())
        finally:
            subprocess.run(["umount", "-l", str(mnt)], check=False)
        return
    root = tmp_path / "stores"
    budget: dict[str, int | None] = {"left": None}  # bytes zarr may still write under `root`; None: no limit
    real_put = zarr_local._put

    def put(path: Path, value: Any, exclusive: bool = False) -> int:
        left = budget["left"]
        if left is not None and Path(path).is_relative_to(root):
            size = memoryview(value.as_buffer_like()).nbytes
            if size > left:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            budget["left"] = left - size
        return int(real_put(path, value, exclusive=exclusive))

    def write_file(path: Path, data: bytes) -> None:  # the runner's work area: chunk files written once
        left = budget["left"]
        if left is not None and Path(path).is_relative_to(root):
            if len(data) > left:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
            budget["left"] = left - len(data)
        real_write(path, data)

    real_write = item_blocks.write_file
    monkeypatch.setattr(zarr_local, "_put", put)
    monkeypatch.setattr(item_blocks, "write_file", write_file)
    yield FullDisk(root, lambda n: budget.update(left=n), lambda: budget.update(left=None))


def test_disk_full_is_a_clear_error_and_resumes(clean: dict, full_disk: FullDisk) -> None:
    from tasks import GenerateAssets, Render

    root = full_disk.root
    assert build(GenerateAssets(profile="smoke", store_root=str(root)))
    full_disk.fill(sum(size for size, _ in clean.values()) // 2)  # half of the Render store fits
    with pytest.raises(stores.StoreError, match="no space left on the device") as err:
        Render(profile="smoke", store_root=str(root)).run()
    assert "free space" in str(err.value)
    assert not list((root / "render").glob("*.zarr")), "no half store"
    assert not list((root / "render").glob("*.tmp-*")), "the temporary was removed"
    kept = len(list((root / "render").glob("*.work/*.done.json")))
    assert 0 < kept < 36, f"the run failed part-way, with {kept} objects finished"
    full_disk.free()
    resumed = Render(profile="smoke", store_root=str(root))
    assert build(resumed)
    assert (resumed.reused, resumed.computed) == (kept, 36 - kept), "the re-run recomputes only what was not kept"
    assert chunk_checksums(stores.open_store("render", root=root)) == clean
