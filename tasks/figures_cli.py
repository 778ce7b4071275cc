"""The figure commands: they open the stores and hand arrays to the figure functions of `pipeline.report`.

`pipeline/` never opens a store, so these entry points live here, one layer above it:

    python -m tasks.figures_cli show-view --view N [--out PNG] [--store-root ROOT]       # make show-view VIEW=N
    python -m tasks.figures_cli show-generated --views 0 5 9 [--out PNG] [--store-root ROOT]  # make show-generated
    python -m tasks.figures_cli assets-sheet [--out PNG] [--size PX] [--seed N] [--cols N] [--grey-others]

`show-view` writes `artifacts/figures/view_<N>.png`, `show-generated` `artifacts/figures/generated.png` and
`assets-sheet` `artifacts/figures/assets_sheet.png` unless `--out` says otherwise.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import stores
from pipeline.report.assets_sheet import DEFAULT_OUT as ASSETS_SHEET_OUT
from pipeline.report.assets_sheet import make_assets_sheet
from pipeline.report.figures import save_figure
from pipeline.report.generated_figure import generated_figure
from pipeline.report.view_figure import view_figure

log = logging.getLogger(__name__)

GENERATED_OUT = Path("artifacts/figures/generated.png")


def view_out(view: int) -> Path:
    """Default PNG of `show-view` for one view."""
    return Path(f"artifacts/figures/view_{view}.png")


def save_view_figure(view: int, out: Path, root: str | None = None) -> Path:
    """`view_figure` of annotated view `view` (from the latest stores under `root`) written to `out`."""
    return save_figure(view_figure(stores.view_data(view, root=root)), Path(out))


def generated_figure_inputs(views: Sequence[int], root: str | None = None) -> dict[str, Any]:
    """The keyword arguments of `generated_figure` for these views: the latest `generated` store and the `render`
    store it was made from (renders, variants, prompts, titles `<category> <object_id>`). For a notebook:
    `generated_figure(**generated_figure_inputs([0, 1]))`."""
    g = stores.open_store("generated", root=root, verify="quick")
    r = stores.open_store("render", fingerprint=g.meta.upstream["render"], root=root, verify="quick")
    cats, ids, vo = r.read("category"), r.read("object_id"), r.read("view_object")
    return {"renders": [r["rgb"][v] for v in views], "variants": [g["rgb"][v] for v in views],
            "prompts": [list(g["prompt"][v]) for v in views],
            "titles": [f"{cats[vo[v]]} {ids[vo[v]]}" for v in views]}


def save_generated_figure(views: Sequence[int], out: Path, root: str | None = None) -> Path:
    """`generated_figure` of these views written to `out`."""
    return save_figure(generated_figure(**generated_figure_inputs(views, root)), Path(out))


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m tasks.figures_cli", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    v = sub.add_parser("show-view", help="one annotated view: RGB, depth, labels, NPCS, posed boxes and joints")
    v.add_argument("--view", type=int, default=0)
    v.add_argument("--out", type=Path, default=None, help="output PNG (default artifacts/figures/view_<N>.png)")
    v.add_argument("--store-root", default=None)
    g = sub.add_parser("show-generated", help="rendered views, their generated images and prompts")
    g.add_argument("--views", type=int, nargs="+", default=[0, 1, 2, 3])
    g.add_argument("--out", type=Path, default=GENERATED_OUT, help=f"output PNG (default {GENERATED_OUT})")
    g.add_argument("--store-root", default=None)
    a = sub.add_parser("assets-sheet", help="one SAPIEN render per category, parts coloured by class")
    a.add_argument("--out", type=Path, default=ASSETS_SHEET_OUT, help=f"output PNG (default {ASSETS_SHEET_OUT})")
    a.add_argument("--size", type=int, default=256, help="tile width and height in pixels (default 256)")
    a.add_argument("--seed", type=int, default=0, help="seed of the first category's object (default 0)")
    a.add_argument("--cols", type=int, default=6, help="tiles per row (default 6)")
    a.add_argument("--grey-others", action="store_true",
                   help="draw the non-part pixels in grey so only the GAParts carry colour")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; returns the exit status."""
    import matplotlib

    matplotlib.use("Agg")
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s: %(name)s: %(message)s")
    if args.command == "show-view":
        save_view_figure(args.view, args.out or view_out(args.view), args.store_root)
    elif args.command == "show-generated":
        save_generated_figure(args.views, args.out, args.store_root)
    else:
        make_assets_sheet(args.out, size=args.size, seed=args.seed, cols=args.cols, grey_others=args.grey_others)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
