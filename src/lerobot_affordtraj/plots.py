"""The project's plots (matplotlib, headless): training loss, success rates with Wilson intervals, per-seed
outcomes. The quickstart, `affordtraj-benchmark --report` and `affordtraj-eval-pose` draw with these, so
every figure has labelled axes and shows its uncertainty the same way.
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .stats import wilson_interval


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int = 120) -> Path:
    """Lay out, write (creating the folder) and close `fig`; returns `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def loss_curve(
    ax, losses: Sequence[tuple[int, float]], label: str = "training loss", color: str | None = None
) -> None:
    """Training loss against step on a log axis (`losses`: (step, loss) pairs as logged; `color`: a
    matplotlib colour, the axis's next one when None)."""
    if losses:
        steps, values = zip(*losses, strict=True)
        ax.plot(steps, values, lw=1.4, label=label, color=color)
        ax.set_yscale("log")
    else:
        ax.text(0.5, 0.5, "no loss logged", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("training step")
    ax.set_ylabel("loss (log scale)")
    ax.grid(alpha=0.3, which="both")


def success_bars(
    ax,
    groups: Sequence[str],
    series: dict[str, Sequence[tuple[int, int] | None]],
    reference: dict[str, Sequence[float | None]] | None = None,
    reference_label: str = "paper",
) -> None:
    """Grouped bars of success rate (%) with 95 % Wilson whiskers.

    groups: x tick labels (e.g. tasks). series: {legend name: per group (successes, episodes) or None}.
    reference: optional {series name: per group a reference rate in % (drawn as black diamonds)}.
    """
    x = np.arange(len(groups))
    width = 0.8 / max(len(series), 1)
    labelled = False
    for j, (name, cells) in enumerate(series.items()):
        rate, lo_err, hi_err = [], [], []
        for cell in cells:
            if not cell or cell[1] <= 0:
                rate.append(np.nan)
                lo_err.append(0.0)
                hi_err.append(0.0)
                continue
            k, n = cell
            lo, hi = wilson_interval(k, n)
            rate.append(100 * k / n)
            lo_err.append(max(100 * (k / n - lo), 0.0))
            hi_err.append(max(100 * (hi - k / n), 0.0))
        xs = x + (j - (len(series) - 1) / 2) * width
        ax.bar(xs, rate, width, yerr=[lo_err, hi_err], capsize=3, label=name)
        ref = (reference or {}).get(name)
        if ref is not None:
            ax.plot(
                xs,
                [np.nan if v is None else v for v in ref],
                "kD",
                markersize=4,
                label=None if labelled else reference_label,
            )
            labelled = True
    ax.set_xticks(x, list(groups))
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.grid(axis="y", alpha=0.3)


def per_seed_strip(ax, seeds: Sequence[int], successes: Sequence[bool]) -> None:
    """One cell per evaluation episode, green = success, red = failure, labelled by its env seed."""
    colours = np.array([[[0.16, 0.67, 0.16] if ok else [0.80, 0.16, 0.16] for ok in successes]])
    ax.imshow(
        colours if len(successes) else np.ones((1, 1, 3)),
        aspect="auto",
        extent=(-0.5, len(successes) - 0.5, 0, 1),
    )
    ax.set_yticks([])
    step = max(1, len(seeds) // 10)
    ax.set_xticks(range(0, len(seeds), step), [str(s) for s in list(seeds)[::step]], fontsize=7, rotation=45)
    ax.set_xlabel("evaluation seed (green = success, red = failure)")
