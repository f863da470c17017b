"""Sensitivity rankings side by side: did training shrink the gaps?

The paper's claim for its curriculum is that the fine-tuned policy's PerfScore depends less on the
variables that hurt the original most. Given two or more `SensitivityResult`s (the same protocol, e.g.
the published GA3C-CADRL and its fine-tune), `compare_markdown` lists per variable each policy's
|PerfScore(easiest) - PerfScore(hardest)| with its paired 95% interval, its PerfScore at both ends, and
the paper's figure for the original; `plot_comparison` draws the gaps as grouped bars.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from marl_evo.evaluation.report import save_figure
from marl_evo.evaluation.sensitivity import PAPER_RANKING, SensitivityResult, format_number
from marl_evo.policies.registry import spec_label

__all__ = ["compare_markdown", "load_result", "plot_comparison"]


def load_result(path: str | Path) -> SensitivityResult:
    """A sensitivity result from its JSON file or the folder `marl-evo sensitivity` wrote it into."""
    path = Path(path)
    if path.is_dir():
        path = path / "sensitivity.json"
    if not path.is_file():
        raise ValueError(f"{path}: no sensitivity result (run `marl-evo sensitivity --out DIR` first)")
    return SensitivityResult.from_json(path.read_text())


def _abs_interval(d: float, low: float, high: float) -> tuple[float, float]:
    """The interval of |d| from the interval [low, high] of d."""
    if low <= 0.0 <= high:
        return 0.0, max(-low, high)
    return min(abs(low), abs(high)), max(abs(low), abs(high))


def _check_same_protocol(results: Sequence[SensitivityResult]) -> None:
    first = results[0].protocol
    for r in results[1:]:
        if (r.protocol.episodes, r.protocol.maps, r.protocol.seed, r.protocol.end_on_collision) != (
                first.episodes, first.maps, first.seed, first.end_on_collision):
            raise ValueError(f"{r.policy}: measured with another protocol ({r.protocol}) than {results[0].policy} "
                             f"({first}); compare results of the same protocol")


def compare_markdown(results: Sequence[SensitivityResult], labels: Sequence[str] | None = None) -> str:
    """The comparison table (variables in the first result's rank order)."""
    if len(results) < 2:
        raise ValueError("compare at least two sensitivity results")
    _check_same_protocol(results)
    labels = list(labels) if labels else [spec_label(r.policy, checkpoint=True) for r in results]
    p = results[0].protocol
    lines = [
        "# Sensitivity rankings compared: " + " vs ".join(f"`{r.policy}`" for r in results),
        "",
        (f"The same protocol for each: {p.episodes} episodes per point on {p.maps} maps, seeds {p.seed}.."
        f"{p.seed + p.episodes - 1}, {'episodes end at the first collision' if p.end_on_collision else 'episodes go on'}. "
        "Gap: |PerfScore(easiest) - PerfScore(hardest)| with the others moderate [95% interval, paired by seed]; "
        "rank in brackets. Paper: its table for the published GA3C-CADRL."),
        "",
    ]
    head = "| variable | " + " | ".join(f"{lab}: gap (rank)" for lab in labels)
    head += " | " + " | ".join(f"{lab}: PerfScore easiest / hardest" for lab in labels) + " | paper GA3C-CADRL |"
    lines += [head, "|---" * (2 * len(results) + 2) + "|"]
    ranks = [{name: i + 1 for i, (name, _) in enumerate(r.ranking)} for r in results]
    for name, _ in results[0].ranking:
        gaps, ends = [], []
        for r, rank in zip(results, ranks):
            v = r[name]
            lo, hi = _abs_interval(v.difference, v.difference_low, v.difference_high)
            gaps.append(f"{format_number(abs(v.difference))} [{format_number(lo)}, {format_number(hi)}] ({rank[name]})")
            ends.append(f"{format_number(v.easiest.perfscore)} / {format_number(v.hardest.perfscore)}")
        paper = PAPER_RANKING.get(name, math.nan)
        lines.append(f"| {name} | " + " | ".join(gaps) + " | " + " | ".join(ends) + f" | {format_number(paper, 4)} |")
    total = [sum(abs(r[name].difference) for name, _ in r.ranking) for r in results]
    lines += ["", "Sum of the gaps: " + ", ".join(f"{lab} {format_number(t)}" for lab, t in zip(labels, total))
              + f" (paper GA3C-CADRL {format_number(sum(PAPER_RANKING.values()), 4)})."]
    return "\n".join(lines) + "\n"


def plot_comparison(results: Sequence[SensitivityResult], path: str | Path, labels: Sequence[str] | None = None) -> Path:
    """Grouped bars of each variable's gap per policy (95% intervals), the paper's GA3C-CADRL beside them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    _check_same_protocol(results)
    labels = list(labels) if labels else [spec_label(r.policy, checkpoint=True) for r in results]
    names = [name for name, _ in results[0].ranking]
    width = 0.8 / (len(results) + 1)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(1.3 * len(names) + 2.5, 4.2))
    for i, (r, lab) in enumerate(zip(results, labels)):
        gaps = [abs(r[n].difference) for n in names]
        bounds = [_abs_interval(r[n].difference, r[n].difference_low, r[n].difference_high) for n in names]
        err = np.array([[g - lo for g, (lo, _) in zip(gaps, bounds)], [hi - g for g, (_, hi) in zip(gaps, bounds)]])
        ax.bar(x + i * width, gaps, width, yerr=np.clip(err, 0, None), capsize=2, label=lab)
    ax.bar(x + len(results) * width, [PAPER_RANKING.get(n, np.nan) for n in names], width, color="0.6",
           label="paper GA3C-CADRL")
    ax.set_xticks(x + width * len(results) / 2)
    ax.set_xticklabels([n.replace("_", " ") for n in names], fontsize=8)
    ax.set_ylabel("|PerfScore(easiest) - PerfScore(hardest)|")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("sensitivity gaps per design variable (others moderate)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
