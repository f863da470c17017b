"""Writing an evaluation's report files: JSON, Markdown and a PNG figure under one name."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure (creating the folder) and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def write_report_files(
    out_dir: str | Path, name: str, json_text: str, markdown: str, plot: Callable[[Path], Any]
) -> dict[str, Path]:
    """Write NAME.json, NAME.md and (through ``plot``) NAME.png into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / f"{name}.json", "markdown": out / f"{name}.md", "png": out / f"{name}.png"}
    paths["json"].write_text(json_text.rstrip("\n") + "\n", encoding="utf-8")
    paths["markdown"].write_text(markdown, encoding="utf-8")
    plot(paths["png"])
    return paths
