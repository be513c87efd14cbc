"""Writing the project's matplotlib figures: one place that lays out, creates the folder, saves, closes."""

from __future__ import annotations

from pathlib import Path


def save_figure(fig, path: str | Path, *, title: str | None = None, dpi: int = 110) -> Path:
    """Give ``fig`` its title, lay it out, write it to ``path`` (folders created) and close it."""
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
