"""Generated images of a few views, as the seed's Figure 2: the rendered view, then its variants, each with its
prompt underneath.

`generated_figure(renders, variants, prompts, titles)` takes arrays and returns the matplotlib Figure; it opens no
store. `make show-generated VIEWS="0 5 9"` (`python -m tasks.figures_cli show-generated --views 0 5 9`) reads them
from the `generated` and `render` stores and writes the PNG; in a notebook,
`tasks.figures_cli.generated_figure_inputs([0, 5, 9])` gives the arguments."""

from __future__ import annotations

import logging
import textwrap
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

log = logging.getLogger(__name__)


def generated_figure(renders: list[np.ndarray], variants: list[np.ndarray], prompts: list[list[str]],
                     titles: list[str]) -> Any:
    """One row per view: render (H,W,3) uint8 titled `render: <title>`, then its K variants (K,H,W,3) uint8, each
    with its prompt (`prompts[row][k]`) underneath."""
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
