"""Depth-conditioned generation: the built-in generator on real renders, and the ControlNet code path with a tiny
random model loaded from disk."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import luigi
import numpy as np
import pytest
from tiny_controlnet import save_tiny_controlnet

import stores
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.generate.builtin import generate_builtin
from pipeline.generate.controlnet import GeneratorConfigError, check_model_dir, depth_to_control, generate_controlnet
from pipeline.generate.prompts import MATERIALS, make_prompt
from pipeline.render.object_views import RenderSpec, render_object
from tasks import GenerateImages


@pytest.fixture(scope="module")
def views(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[dict, np.ndarray, str]]:
    root = tmp_path_factory.mktemp("gen")
    out = []
    for i, cat in enumerate(("StorageFurniture", "Microwave", "KitchenPot")):
        folder = write_generated(cat, f"g{i}", 40 + i, root / cat)
        arrays, meta = render_object(RenderSpec(f"g{i}", cat, str(folder), 2, 200, 35.0, 3 + i))
        info = read_object(folder)
        cls = np.zeros(len(meta["link_names"]), np.int64)
        for p in info.parts:
            cls[meta["link_names"].index(p.link)] = PART_BY_NAME[p.cls].id
        out.append((arrays, cls, cat))
    return out


def _edges(img: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
    return np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))


def test_builtin_is_pixel_aligned_with_the_render(views: list) -> None:
    """Edges of the generated image follow the depth silhouette: strong along it, none in the background away
    from it, so the render's masks and NPCS still apply to every variant."""
    for arrays, cls, cat in views:
        depth, seg, K = arrays["depth"][0], arrays["link_seg"][0], arrays["K"][0]
        fg = (seg >= 0).astype(np.uint8)
        boundary = (fg - cv2.erode(fg, np.ones((3, 3), np.uint8))).astype(bool)
        far_bg = ~cv2.dilate(fg, np.ones((9, 9), np.uint8)).astype(bool)
        for seed in range(3):
            img, _ = generate_builtin(depth, seg, K, cls, cat, seed)
            assert img.shape == (*depth.shape, 3) and img.dtype == np.uint8
            e = _edges(img)
            assert np.median(e[boundary]) > 4 * np.percentile(e[far_bg], 99) + 1, f"{cat} seed {seed}"


def test_builtin_variants_differ_and_repeat(views: list) -> None:
    arrays, cls, cat = views[0]
    depth, seg, K, rgb = arrays["depth"][1], arrays["link_seg"][1], arrays["K"][1], arrays["rgb"][1]
    fg = seg >= 0
    imgs = [generate_builtin(depth, seg, K, cls, cat, s)[0] for s in (1, 2, 3)]
    for i in range(3):
        assert np.abs(imgs[i].astype(int) - rgb.astype(int))[fg].mean() > 15, "differs from the render"
        for j in range(i):
            assert np.abs(imgs[i].astype(int) - imgs[j].astype(int))[fg].mean() > 15, "variants differ"
    again, prompt = generate_builtin(depth, seg, K, cls, cat, 2)
    assert again.tobytes() == imgs[1].tobytes(), "same seed, same bytes"
    assert isinstance(prompt, str) and prompt


def test_prompts_name_known_materials() -> None:
    rng = np.random.default_rng(0)
    seen = set()
    for cat in ("Microwave", "StorageFurniture", "Bucket"):
        for _ in range(20):
            p = make_prompt(rng, cat, [1, 3, 4])
            assert p.body in MATERIALS and p.body in p.text and all(m in MATERIALS for m in p.parts.values())
            seen.add(p.text)
    assert len(seen) > 30, "prompts vary"


def test_depth_control_image_near_is_bright() -> None:
    depth = np.zeros((4, 4), np.float32)
    depth[1, 1], depth[2, 2] = 1.0, 2.0
    img = depth_to_control(depth)
    assert img.shape == (4, 4, 3) and img[1, 1, 0] > img[2, 2, 0] > 0 and img[0, 0, 0] == 0


def test_controlnet_missing_or_incomplete_directory(tmp_path: Path) -> None:
    with pytest.raises(GeneratorConfigError, match=r"\[generate\]|controlnet_dir"):
        check_model_dir("")
    with pytest.raises(GeneratorConfigError, match="does not exist"):
        check_model_dir(tmp_path / "nope")
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "model_index.json").write_text("{}")
    with pytest.raises(GeneratorConfigError, match="incomplete: it lacks unet, vae"):
        check_model_dir(tmp_path / "half")


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_tiny_controlnet(tmp_path_factory.mktemp("models") / "tiny-controlnet")


def test_controlnet_runs_from_disk_on_cpu(tiny_model: Path, views: list) -> None:
    arrays, _, _ = views[1]
    depth = arrays["depth"][0]
    img = generate_controlnet(tiny_model, depth, "a brushed steel microwave", seed=3, steps=2)
    assert img.shape == (*depth.shape, 3) and img.dtype == np.uint8
    again = generate_controlnet(tiny_model, depth, "a brushed steel microwave", seed=3, steps=2)
    assert np.array_equal(img, again)
    odd = generate_controlnet(tiny_model, depth[:-3, :-5], "a box", seed=1, steps=2)  # not a multiple of 8
    assert odd.shape == (depth.shape[0] - 3, depth.shape[1] - 5, 3)


def test_generate_images_stage(tmp_path: Path, store_root: Path, tiny_model: Path) -> None:
    tree = tmp_path / "tree"
    for i, cat in enumerate(("Microwave", "Bucket")):
        write_generated(cat, f"{10 + i}", i, tree / f"{10 + i}")
    shutil.copytree(tree / "10", tree / "12")
    (tree / "12" / "textured_objs" / "link_0.obj").write_text("v 0 0 0\n")  # a mesh SAPIEN cannot read: skipped
    assert luigi.build([GenerateImages(profile="smoke", assets_root=str(tree))], local_scheduler=True,
                       log_level="WARNING")
    g, r = stores.open("generated"), stores.open("render")
    assert "12" in {s.key for s in r.meta.skipped}
    assert g["rgb"].shape[:2] == (r["rgb"].shape[0], 1) and g["rgb"].shape[2:] == r["rgb"].shape[1:]
    assert g.group.attrs["backend"] == "builtin" and g.stage_meta["backend"] == "builtin"
    assert {(s.key, s.reason) for s in r.meta.skipped} <= {(s.key, s.reason) for s in g.meta.skipped}
    prompts = g.read("prompt")
    assert prompts.shape == (r["rgb"].shape[0], 1) and all(p for p in prompts.ravel())
    fg = r.read("link_seg") >= 0
    diff = np.abs(g.read("rgb")[:, 0].astype(int) - r.read("rgb").astype(int))
    assert diff[fg].mean() > 15
    # the ControlNet backend through the same stage, from the tiny model on disk
    task = GenerateImages(profile="smoke", assets_root=str(tree), backend="controlnet", controlnet_dir=str(tiny_model),
                          steps=2)
    assert task.fingerprint != GenerateImages(profile="smoke", assets_root=str(tree)).fingerprint
    assert luigi.build([task], local_scheduler=True, log_level="WARNING")
    c = stores.open("generated")
    assert c.group.attrs["backend"] == "controlnet" and c["rgb"].shape == g["rgb"].shape
    from tasks.figures_cli import save_generated_figure

    out = save_generated_figure([0, 1], tmp_path / "fig.png")
    assert out.stat().st_size > 10_000
    bad = GenerateImages(profile="smoke", assets_root=str(tree), backend="controlnet",
                         controlnet_dir=str(tmp_path / "missing"))
    assert not luigi.build([bad], local_scheduler=True, log_level="CRITICAL")
