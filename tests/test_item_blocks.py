"""The per-item work area: each item's chunks are encoded once, exactly as zarr encodes them in the final store,
and moved into it; small arrays are read back; rows equal to the fill value are not stored, as zarr does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import zarr

from schemas import ArraySpec
from tasks.item_blocks import ItemBlocks, create_array

SPECS = {
    "rgb": ArraySpec("rgb", "uint8", ("view", "row", "col", "channel"), chunk_lead=1),
    "depth": ArraySpec("depth", "float32", ("view", "row", "col"), chunk_lead=1, fill_value=float("nan")),
    "seg": ArraySpec("seg", "int16", ("view", "row", "col"), chunk_lead=1, fill_value=-1),
    "K": ArraySpec("K", "float64", ("view", "i", "j")),
    "names": ArraySpec("names", "str", ("object", "link"), fill_value=""),
}


def _arrays(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    depth = rng.random((n, 6, 5), dtype=np.float32)
    depth[1] = np.nan  # a whole row at the fill value: zarr stores no chunk for it
    seg = rng.integers(-1, 4, (n, 6, 5)).astype(np.int16)
    seg[0] = -1
    return {"rgb": rng.integers(0, 255, (n, 6, 5, 3), dtype=np.uint8), "depth": depth, "seg": seg,
            "K": rng.random((n, 3, 3)), "names": np.array([["base", "door"]])}


def test_moved_chunks_are_the_bytes_zarr_writes(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    blocks = ItemBlocks(tmp_path / "work", SPECS)
    items = {"a": _arrays(rng, 3), "b": _arrays(rng, 2)}
    for key, arrays in items.items():
        blocks.save(key, arrays, {"n": len(arrays["rgb"])})
    assert blocks.has("a") and blocks.has("b") and blocks.n_done() == 2
    np.testing.assert_array_equal(blocks.load("a", "seg"), items["a"]["seg"])  # decoded back from the chunks
    np.testing.assert_array_equal(blocks.load("b", "K"), items["b"]["K"])

    ours = zarr.open_group(str(tmp_path / "ours.zarr"), mode="w", zarr_format=3)
    ref = zarr.open_group(str(tmp_path / "ref.zarr"), mode="w", zarr_format=3)
    for name in ("rgb", "depth", "seg"):
        whole = np.concatenate([items["a"][name], items["b"][name]])
        create_array(ours, SPECS[name], whole.shape)
        create_array(ref, SPECS[name], whole.shape)[...] = whole  # zarr's own encoding, one write
        blocks.move_chunks("a", name, tmp_path / "ours.zarr" / name, 0)
        blocks.move_chunks("b", name, tmp_path / "ours.zarr" / name, 3)
        np.testing.assert_array_equal(np.asarray(ours[name][...]), whole)
        files = sorted(p.relative_to(tmp_path / "ref.zarr") for p in (tmp_path / "ref.zarr" / name).rglob("*")
                       if p.is_file() and p.name != "zarr.json")
        assert files == sorted(p.relative_to(tmp_path / "ours.zarr") for p in (tmp_path / "ours.zarr" / name)
                               .rglob("*") if p.is_file() and p.name != "zarr.json")
        for f in files:
            assert (tmp_path / "ours.zarr" / f).read_bytes() == (tmp_path / "ref.zarr" / f).read_bytes(), f
    assert not (tmp_path / "ref.zarr" / "depth" / "c" / "1").exists(), "zarr skips a chunk at the fill value"


def test_an_item_is_done_only_once_its_marker_is_written(tmp_path: Path) -> None:
    blocks = ItemBlocks(tmp_path / "work", SPECS)
    with pytest.raises(ValueError, match="not in the stage's contract"):
        blocks.save("x", {"bogus": np.zeros(3)}, {})
    with pytest.raises(ValueError, match="dimensions"):
        blocks.save("x", {"K": np.zeros((3, 3))}, {})
    assert not blocks.has("x"), "a failed save leaves no done item"
    blocks.save("x", {"K": np.zeros((1, 3, 3))}, {"why": "ok"})
    assert blocks.has("x") and blocks.info("x")["info"] == {"why": "ok"}
