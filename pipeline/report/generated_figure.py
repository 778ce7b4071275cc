"""Generated images of a few views, as the seed's Figure 2: the rendered view, then its variants, each with its
prompt underneath. `python -m pipeline.report.generated_figure --views 0 5 9` or `make show-generated`."""

from __future__ import annotations

import argparse
import logging
import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.report.figures import save_figure  # noqa: E402

log = logging.getLogger(__name__)


def generated_figure(renders: list[np.ndarray], variants: list[np.ndarray], prompts: list[list[str]],
                     titles: list[str]) -> Any:
    """One row per view: render (H,W,3), then its K variants (K,H,W,3) with their prompts."""
    k = variants[0].shape[0]
    fig, axes = plt.subplots(len(renders), k + 1, figsize=(3.2 * (k + 1), 3.6 * len(renders)), squeeze=False)
    for row, (rgb, var, pr, title) in enumerate(zip(renders, variants, prompts, titles, strict=True)):
        axes[row, 0].imshow(rgb)
        axes[row, 0].set_title(f"render: {title}", fontsize=9)
        for j in range(k):
            axes[row, j + 1].imshow(var[j])
            axes[row, j + 1].set_xlabel("\n".join(textwrap.wrap(pr[j], 38)), fontsize=8)
        for ax in axes[row]:
            ax.set_xticks([])
            ax.set_yticks([])
    fig.tight_layout()
    return fig


def save_generated_figure(views: list[int], out: Path, root: str | None = None) -> Path:
    import stores

    g = stores.open_store("generated", root=root, verify="quick")
    r = stores.open_store("render", fingerprint=g.meta.upstream["render"], root=root, verify="quick")
    cats, ids, vo = r.read("category"), r.read("object_id"), r.read("view_object")
    fig = generated_figure([r["rgb"][v] for v in views], [g["rgb"][v] for v in views],
                           [list(g["prompt"][v]) for v in views], [f"{cats[vo[v]]} {ids[vo[v]]}" for v in views])
    return save_figure(fig, out)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--views", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--out", type=Path, default=Path("artifacts/figures/generated.png"))
    ap.add_argument("--store-root", default=None)
    args = ap.parse_args(argv)
    save_generated_figure(args.views, args.out, args.store_root)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
