"""Training curves PNG (RUN_DIR/curves.png) from the CSV log."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from .logging_utils import read_csv

#: Series with at most this many points are drawn with a marker at each point (a line through
#: two or three points, or a single point, is otherwise hard to see or invisible).
MARKER_MAX_POINTS = 30

LOSS_KEYS = ("total", "mll", "l1", "pc", "smooth")


def _pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend, without its one-off font-cache message."""
    logging.getLogger("matplotlib").setLevel(logging.ERROR)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _series(rows: list[dict[str, str]], key: str) -> list[tuple[float, float]]:
    return [(float(r["step"]), float(r[key])) for r in rows if r.get(key)]


def curve_figure(rows: list[dict[str, str]]) -> Any:
    """The two-panel figure: loss terms, and validation Abs Rel (or "no validation")."""
    plt = _pyplot()
    fig, (ax, av) = plt.subplots(1, 2, figsize=(10, 3.5))
    for key in LOSS_KEYS:
        pts = _series(rows, key)
        if pts:
            ax.plot(*zip(*pts), label=key, marker="o" if len(pts) <= MARKER_MAX_POINTS else None, markersize=3)
    ax.set_xlabel("step")
    ax.set_title("training losses")
    if ax.lines:
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no loss rows yet", ha="center", va="center", transform=ax.transAxes)
    val = _series(rows, "val_abs_rel")
    if val:
        av.plot(*zip(*val), marker="o", markersize=4)
    else:
        av.text(
            0.5,
            0.5,
            "no validation\n(no --val-split, an empty split, or no dense GT)",
            ha="center",
            va="center",
            transform=av.transAxes,
        )
        av.set_xticks([])
        av.set_yticks([])
    av.set_xlabel("step")
    av.set_title("validation Abs Rel")
    fig.tight_layout()
    return fig


def plot_curves(run_dir: Path) -> Path | None:
    """Loss terms and validation Abs Rel against the step; None when there is nothing to plot."""
    csv_path = run_dir / "log.csv"
    if not csv_path.is_file():
        return None
    rows = read_csv(csv_path)
    if not rows:
        return None
    plt = _pyplot()
    fig = curve_figure(rows)
    out = run_dir / "curves.png"
    tmp = run_dir / "curves.tmp.png"
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(out)
    return out
