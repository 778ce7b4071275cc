"""The views training reads, from the arrays of the `points`, `annotate`, `render` and `generated` stores
(`ViewArrays`, named in the task layer; docs/conventions.md §10).

- `select_views`: the training views of the `train` objects, split into train and validation by object, the
  validation objects drawn by the root seed and covering the part classes (`validation_objects`, about
  `val_fraction` of them, the same for every method); views without a GAPart are left out (the reference drops them). `intra_test` and `outer_test`
  objects are never read.
- `ViewReader.view`: one view as the network takes it: xyz in the unit-ball frame, rgb / 255 from a colour source
  (0 = the render, k >= 1 = generated variant k - 1, pixel-aligned with the render, same labels), per-point labels,
  the point pixels on the 2D teacher's crop and the crop itself (224x224 around the object).
- `collate`: views -> one `Batch` (instance ids unique over the batch).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from pipeline.perception.forward import Batch
from pipeline.perception.inputs import Augmentation, augment_view, network_input
from pipeline.perception.voxels import crop_pixels
from pipeline.seeding import derive_seed


class ArraySource(Protocol):
    """What a reader needs of a store (`stores.Store` is one): whole arrays by name, and lazy arrays to slice."""

    def read(self, name: str) -> np.ndarray: ...

    def __getitem__(self, name: str) -> Any: ...


CROP = 224
"""side of the 2D teacher's input crop (pixels)"""
GRID_3D = 223
"""side of the pixel grid the 3D features are laid on for the semantic adaptor"""
GRID_2D = 112
"""side of the 2D teacher's feature map"""


COVER_MIN_HOLDERS = 3
"""a part class is sought among the validation objects only when at least this many `train` objects hold it, so
training keeps at least two of them"""


def validation_objects(object_ids: Sequence[str], fraction: float, seed: int,
                       object_classes: Mapping[str, Collection[int]] | None = None) -> list[str]:
    """The `train` objects held out for early stopping and for choosing settings: round(fraction * n) of them (at
    least one when fraction > 0 and there are two or more objects), taken in the order of a seeded hash of (root
    seed, object id). With `object_classes` (object id -> the part classes its views hold) the choice first covers
    the part classes, rarest first: for each class held by at least `COVER_MIN_HOLDERS` objects and not yet held
    out, the first object in hash order that holds it; the rest in hash order. (Drawn by the hash alone, `quick`'s 9
    validation objects held no drawer, lid or round handle, so no setting could be chosen for them.) The choice
    depends on the seed, the ids and their classes only, so every method holds out the same objects."""
    ids = sorted(set(str(o) for o in object_ids))
    if fraction <= 0 or len(ids) < 2:
        return []
    n = min(len(ids) - 1, max(1, round(fraction * len(ids))))
    order = sorted(ids, key=lambda o: derive_seed(seed, "validation", o))
    picked: list[str] = []
    if object_classes:
        classes = {o: {int(c) for c in object_classes.get(o, ())} for o in ids}
        holders = Counter(c for o in ids for c in classes[o])
        covered: set[int] = set()
        for c in sorted((c for c, k in holders.items() if k >= COVER_MIN_HOLDERS), key=lambda c: (holders[c], c)):
            if len(picked) == n:
                break
            if c not in covered:
                o = next(o for o in order if c in classes[o] and o not in picked)
                picked.append(o)
                covered |= classes[o]
    picked += [o for o in order if o not in picked][:n - len(picked)]
    return sorted(picked)


def object_part_classes(view_object: np.ndarray, object_ids: np.ndarray, inst_view: np.ndarray,
                        inst_class: np.ndarray) -> dict[str, set[int]]:
    """object id -> the part classes (1-9) of the instances its views hold. view_object (V,) an index into
    object_ids (O,); inst_view (I,) a view row, inst_class (I,) its class (the annotate store's instance table)."""
    ids, vo = np.asarray(object_ids), np.asarray(view_object)
    out: dict[str, set[int]] = {}
    for v, c in zip(np.asarray(inst_view).tolist(), np.asarray(inst_class).tolist(), strict=True):
        out.setdefault(str(ids[vo[v]]), set()).add(int(c))
    return out


@dataclass(frozen=True)
class ViewSelection:
    """Rows of the points store (ascending) used for training and for validation, and the held-out objects."""

    train: np.ndarray
    val: np.ndarray
    val_objects: list[str]
    n_without_part: int


def select_views(view_object: np.ndarray, has_part: np.ndarray, object_ids: np.ndarray, split: np.ndarray,
                 inst_view: np.ndarray, inst_class: np.ndarray, val_fraction: float, seed: int) -> ViewSelection:
    """Views of `train` objects that hold some GAPart, split by object into train and validation (the validation
    objects cover the part classes, `validation_objects`). view_object (V,) the object of each points view (index
    into the render store's object table), has_part (V,) bool, object_ids and split (O,) the render store's object
    table, inst_view and inst_class (I,) the annotate store's instance table."""
    ids = np.asarray(object_ids)
    train_obj = np.flatnonzero(np.asarray(split) == "train")
    classes = object_part_classes(view_object, ids, inst_view, inst_class)
    val_ids = set(validation_objects(ids[train_obj].tolist(), val_fraction, seed, classes))
    is_train_obj = np.isin(view_object, train_obj)
    usable = is_train_obj & has_part
    is_val = np.isin(ids[view_object], sorted(val_ids)) if val_ids else np.zeros(len(view_object), bool)
    return ViewSelection(np.flatnonzero(usable & ~is_val), np.flatnonzero(usable & is_val), sorted(val_ids),
                         int((is_train_obj & ~has_part).sum()))


def generated_rows(view_object: np.ndarray, object_ids: np.ndarray, skipped: Sequence[str], n_generated: int
                   ) -> np.ndarray:
    """(V_render,) int64: the row of each render view in the generated store (-1 where its object was skipped
    there). Generated rows follow the render's views, object by object, leaving out the objects it skipped.
    view_object (V_render,) and object_ids (O,) from the render store; skipped: the generated store's skipped keys;
    n_generated: its number of rows."""
    view_object, ids = np.asarray(view_object), np.asarray(object_ids)
    keep = ~np.isin(ids[view_object], sorted(skipped)) if len(skipped) else np.ones(len(view_object), bool)
    out = np.full(len(view_object), -1, np.int64)
    out[keep] = np.arange(int(keep.sum()))
    if int(keep.sum()) != n_generated:
        raise ValueError(f"the generated store has {n_generated} views, the render store {int(keep.sum())} outside "
                         "the objects generation skipped: they do not belong together")
    return out


def square_box(pixel: np.ndarray, margin: float = 0.1, minimum: int = 16) -> tuple[int, int, int]:
    """The square crop around a view's points: pixel (N,2) (row, col) image pixels -> (top, left, side) in pixels,
    centred on the points' bounding box, its side the box's longer side times (1 + margin), at least `minimum`. The
    crop may reach past the image border (`crop_image` pads there)."""
    lo, hi = pixel.min(0).astype(np.float64), pixel.max(0).astype(np.float64) + 1.0
    side = max(minimum, int(np.ceil((hi - lo).max() * (1.0 + margin))))
    centre = (lo + hi) / 2.0
    top, left = (int(np.floor(c - side / 2.0)) for c in centre)
    return top, left, side


def crop_image(image: np.ndarray, top: int, left: int, side: int, size: int = CROP) -> torch.Tensor:
    """image (H,W,3) uint8 -> (3,size,size) float32 in [0,1]: the square of `side` pixels at (top, left), outside
    the image padded with 0 (the render's background colour), resized with antialiased bilinear interpolation
    (pixel centres to pixel centres, as `crop_pixels` maps points)."""
    h, w = image.shape[:2]
    pad = max(0, -top, -left, top + side - h, left + side - w)
    if pad:
        image = np.pad(image, ((pad, pad), (pad, pad), (0, 0)))
    sq = image[top + pad: top + pad + side, left + pad: left + pad + side]
    t = torch.from_numpy(np.ascontiguousarray(sq)).permute(2, 0, 1)[None].to(torch.float32) / 255.0
    return F.interpolate(t, size=(size, size), mode="bilinear", antialias=True, align_corners=False)[0]


@dataclass
class View:
    """One view as training reads it (arrays over its N points): xyz (N,3) unit ball, rgb (N,3) in [0,1], sem (N,),
    ins (N,) local instance index (-1 none), npcs (N,3), ins_class (I,) 1-9, and for distillation grid3 (N,2) /
    grid2 (N,2) the points' pixels on the 223 and 112 grids of the crop, crop (3,224,224) (or None)."""

    key: int
    xyz: np.ndarray
    rgb: np.ndarray
    sem: np.ndarray
    ins: np.ndarray
    npcs: np.ndarray
    ins_class: np.ndarray
    grid3: np.ndarray
    grid2: np.ndarray
    crop: torch.Tensor | None


@dataclass(frozen=True)
class LabelArrays:
    """The annotate store's per-point labels, per points view V: sem / ins (V,N), npcs (V,N,3) (lazy arrays may do),
    and per annotated instance its view, its index in the view and its class."""

    sem: Any
    ins: Any
    npcs: Any
    inst_view: np.ndarray
    inst_index: np.ndarray
    inst_class: np.ndarray

    def instance_order(self) -> np.ndarray:
        """(I,) the instance rows sorted by (view, index in the view): each view's instances in index order."""
        return np.lexsort((np.asarray(self.inst_index), np.asarray(self.inst_view)))


@dataclass(frozen=True)
class ViewArrays(LabelArrays):
    """The arrays the views are read from, by role (the task layer names them: `tasks.training_stage.view_arrays`):
    the labels, and per points view V xyz (V,N,3) camera frame, rgb (V,N,3) uint8, pixel (V,N,2), center (V,3),
    radius (V,), render_view (V,) its render row; per render view R: render_rgb (R,H,W,3) uint8; and the generated
    variants generated_rgb (G,K,H,W,3) with generated_row (R,) each render view's row there (-1: none), or None
    without them. Per-view arrays may be lazy (zarr), so that a `paper`-sized set need not fit in memory; they are
    read one view at a time."""

    xyz: Any = None
    rgb: Any = None
    pixel: Any = None
    center: Any = None
    radius: Any = None
    render_view: Any = None
    render_rgb: Any = None
    generated_rgb: Any | None = None
    generated_row: np.ndarray | None = None


VIEW_CACHE_MB = 2048
"""memory for the views a reader keeps (`ViewReader`): `quick`'s 273 views take about 0.4 GB per colour source"""


def _view_bytes(view: View) -> int:
    arrays = (view.xyz, view.rgb, view.sem, view.ins, view.npcs, view.ins_class, view.grid3, view.grid2)
    return sum(int(np.asarray(a).nbytes) for a in arrays)


class ViewReader:
    """Reads training views from `ViewArrays` (one view at a time), keeping each view it reads without its crop in
    memory (up to `cache_mb`; beyond it a view is read again each time): every epoch reads every training view,
    and a read from the stores (six zarr chunks, and for a generated source its whole image) is 27-33 ms, a tenth of
    a training step's time on `quick`. A kept view is the same object each time; nothing that reads views writes
    into their arrays (augmentation makes new ones)."""

    def __init__(self, arrays: ViewArrays, cache_mb: int = VIEW_CACHE_MB) -> None:
        self.arrays = a = arrays
        order = a.instance_order()
        self._inst_view = np.asarray(a.inst_view)[order]
        self._inst_class = np.asarray(a.inst_class)[order].astype(np.int64)
        self._kept: dict[tuple[int, int], View] = {}
        self._kept_bytes, self._limit = 0, int(cache_mb) << 20
        self.reads = 0
        """views read from the arrays (not from memory)"""

    @property
    def n_sources(self) -> int:
        """Colour sources per view: the render, plus each generated variant."""
        gen = self.arrays.generated_rgb
        return 1 + (int(gen.shape[1]) if gen is not None else 0)

    def image(self, v: int, source: int) -> np.ndarray:
        """(H,W,3) uint8 image of points view v: the render (source 0) or generated variant source - 1."""
        rv = int(self.arrays.render_view[v])
        if source == 0:
            return np.asarray(self.arrays.render_rgb[rv])
        gen, rows = self.arrays.generated_rgb, self.arrays.generated_row
        if gen is None or rows is None or not 0 < source < self.n_sources:
            raise ValueError(f"colour source {source} does not exist (sources: 0 .. {self.n_sources - 1})")
        row = int(rows[rv])
        if row < 0:
            raise ValueError(f"view {v} has no generated images (its object was skipped by GenerateImages)")
        return np.asarray(gen[row, source - 1])

    def view(self, v: int, source: int = 0, with_crop: bool = False) -> View:
        """Points view v with colours from `source` (0 render, k generated variant k - 1); without its crop from
        memory when it was read before (`read_view` reads it)."""
        if with_crop:
            return self.read_view(v, source, True)
        key = (int(v), int(source))
        got = self._kept.get(key)
        if got is None:
            got = self.read_view(v, source, False)
            size = _view_bytes(got)
            if self._kept_bytes + size <= self._limit:
                self._kept[key] = got
                self._kept_bytes += size
        return got

    def read_view(self, v: int, source: int = 0, with_crop: bool = False) -> View:
        """Points view v with colours from `source`, read from the arrays."""
        self.reads += 1
        a = self.arrays
        pixel = np.asarray(a.pixel[v]).astype(np.int64)
        if source == 0 and not with_crop:
            rgb_u8 = np.asarray(a.rgb[v])
            image = None
        else:
            image = self.image(v, source)
            rgb_u8 = image[pixel[:, 0], pixel[:, 1]]
        xyz, rgb = network_input(np.asarray(a.xyz[v]), rgb_u8, a.center[v], float(a.radius[v]))
        ins = np.asarray(a.ins[v]).astype(np.int64)
        s, e = np.searchsorted(self._inst_view, [v, v + 1])
        top, left, side = square_box(pixel)
        pt = torch.from_numpy(pixel)
        return View(v, xyz, rgb, np.asarray(a.sem[v]).astype(np.int64), np.where(ins >= 0, ins, -1),
                    np.asarray(a.npcs[v]), self._inst_class[s:e],
                    crop_pixels(pt, top, left, side, GRID_3D).numpy(), crop_pixels(pt, top, left, side, GRID_2D).numpy(),
                    crop_image(image, top, left, side) if with_crop and image is not None else None)


def augmented(view: View, aug: Augmentation, rng: np.random.Generator) -> View:
    """`view` under `aug` (`pipeline.perception.inputs.augment_view`: NPCS kept consistent), rescaled into the
    unit ball if the scale pushed a point out (a uniform scale: the targets do not change)."""
    none = np.zeros((0, 3))
    out = augment_view(aug, rng, view.xyz, view.rgb, view.npcs, view.sem, np.zeros((0, 3, 3)), none, none,
                       np.zeros(0, np.int64))
    xyz = out["xyz"]
    peak = float(np.abs(xyz).max()) if len(xyz) else 0.0
    if peak > 1.0 - 1e-4:
        xyz = (xyz / (peak / (1.0 - 1e-4))).astype(np.float32)
    return View(view.key, xyz, out["rgb"], view.sem, view.ins, out["npcs"], view.ins_class, view.grid3, view.grid2,
                view.crop)


def collate(views: Sequence[View], device: torch.device | str = "cpu") -> Batch:
    """Concatenate views over points; instance ids are offset so that they are unique over the batch."""
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in ("xyz", "rgb", "batch", "sem", "ins", "npcs")}
    classes: list[np.ndarray] = []
    offset = 0
    for b, v in enumerate(views):
        parts["xyz"].append(torch.from_numpy(np.asarray(v.xyz, np.float32)))
        parts["rgb"].append(torch.from_numpy(np.asarray(v.rgb, np.float32)))
        parts["batch"].append(torch.full((len(v.xyz),), b, dtype=torch.int64))
        parts["sem"].append(torch.from_numpy(v.sem))
        parts["ins"].append(torch.from_numpy(np.where(v.ins >= 0, v.ins + offset, -1)))
        parts["npcs"].append(torch.from_numpy(np.asarray(v.npcs, np.float32)))
        classes.append(v.ins_class)
        offset += len(v.ins_class)
    cat = {k: torch.cat(t).to(device) for k, t in parts.items()}
    return Batch(**cat, ins_class=torch.from_numpy(np.concatenate(classes) if classes else np.zeros(0, np.int64))
                 .to(device))
