"""The report's tolerance curve (docs/conventions.md §11): the oracle's success per task on the `train` split with
its part boxes moved by a known error (`pipeline.manipulation.estimate_noise`), one cell of the profile's
`tolerance_grid` per ManipulationBenchmark run. The exact cell runs the pool of drawn candidates; a noisy cell runs the
candidates the exact oracle completed (as every other method does), so its rate is the share of the heuristics'
own successes that survive the error. A figure (that share against error, per task) and a table."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.manipulation.task_spec import TASK_SPECS
from pipeline.report.manipulation_report import TASK_TITLES

Cell = tuple[float, float]
"""(metres, degrees) of box error"""


def cell_label(cell: Cell) -> str:
    shift, turn = cell
    if shift == 0 and turn == 0:
        return "exact"
    return " + ".join(x for x in (f"{shift * 100:g} cm" if shift else "", f"{turn:g}°" if turn else "") if x)


def success_by_cell(cells: Mapping[Cell, Mapping[str, np.ndarray]]) -> dict[Cell, dict[str, tuple[int, int]]]:
    """cell -> task -> (successes, episodes), from each cell's columns task, success."""
    out: dict[Cell, dict[str, tuple[int, int]]] = {}
    for cell, cols in cells.items():
        task, success = np.asarray(cols["task"]), np.asarray(cols["success"], bool)
        out[cell] = {t: (int(success[task == t].sum()), int((task == t).sum())) for t in TASK_SPECS}
    return out


def tolerance_markdown(counts: Mapping[Cell, Mapping[str, tuple[int, int]]]) -> str:
    """Markdown: one row per task, one column per cell (in the grid's order), 'k/n'."""
    cells = list(counts)
    lines = ["| task | " + " | ".join(cell_label(c) for c in cells) + " |", "|---|" + "---|" * len(cells)]
    for t in TASK_SPECS:
        lines.append(f"| {TASK_TITLES[t]} | " + " | ".join(
            f"{k}/{n}" if n else "–" for k, n in (counts[c][t] for c in cells)) + " |")
    return "\n".join(lines) + "\n"


def _rate(cell: Cell, k: int, n: int) -> float:
    """The share of the exact oracle's successes a cell keeps: the exact cell 1 by definition (when it has any)."""
    return 1.0 if cell == (0.0, 0.0) else k / n


def _axis(counts: Mapping[Cell, Mapping[str, tuple[int, int]]], along: int) -> list[Cell]:
    """The cells with no error on the other axis, by error on this one (translation 0, rotation 1)."""
    return sorted((c for c in counts if c[1 - along] == 0), key=lambda c: c[along])


def tolerance_figure(counts: Mapping[Cell, Mapping[str, tuple[int, int]]]) -> Any:
    """Two panels: success rate per task against translation error (no rotation error) and against rotation error
    (no translation error); cells with both errors are drawn as labelled markers on the right panel's edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    both = [c for c in counts if c[0] > 0 and c[1] > 0]
    for ax, along, unit, scale in ((axes[0], 0, "translation error (cm)", 100.0), (axes[1], 1, "rotation error (°)",
                                                                                      1.0)):
        cells = _axis(counts, along)
        for t in TASK_SPECS:
            pts = [(c[along] * scale, _rate(c, *counts[c][t])) for c in cells
                   if counts[c][t][1] and (c != (0.0, 0.0) or counts[c][t][0])]
            if pts:
                ax.plot(*zip(*pts, strict=True), marker="o", label=TASK_TITLES[t])
        ax.set_xlabel(unit)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    for c in both:
        for i, t in enumerate(TASK_SPECS):
            k, n = counts[c][t]
            if n:
                axes[1].scatter([c[1]], [k / n], marker="x", color=f"C{i}")
        axes[1].annotate(cell_label(c), (c[1], 0.0), fontsize=7, ha="center")
    axes[0].set_ylabel("share of the exact oracle's successes")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Oracle with its part boxes moved by a known error, train split (x: both errors at once)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def grid_cells(grid: Sequence[str]) -> list[Cell]:
    """The profile's `tolerance_grid` ('METRES,DEGREES' each) as cells."""
    from pipeline.manipulation.estimate_noise import parse_noise

    return [(parse_noise(g).shift, parse_noise(g).turn) for g in grid]


def cell_params(cell: str) -> dict[str, str]:
    """A cell's ManipulationBenchmark parameters beyond the oracle's: the train split and the noise ('' for the
    exact cell, so that it is the one exact train oracle every noisy cell reads)."""
    from pipeline.manipulation.estimate_noise import parse_noise

    return {"splits": "train", "estimate_noise": "" if parse_noise(cell).exact else cell}
