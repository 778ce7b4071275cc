"""Saving matplotlib figures the same way everywhere."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def save_figure(fig: Any, out: Path, dpi: int = 90) -> Path:
    """Write `fig` to `out` (folders created), close it, log where it went; returns `out`."""
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    log.info("wrote %s", out)
    return out


def figure_png(fig: Any, dpi: int = 90) -> bytes:
    """`fig` as PNG bytes, the figure closed (for a store's path, which need not be a local folder)."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()
