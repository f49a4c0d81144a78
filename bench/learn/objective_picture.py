"""The picture of control 2 (`objective.py`): where the loss at the truth is higher than the model's."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_picture(path: Path, frame: dict, maps: dict, regions: np.ndarray) -> None:
    """Rows: the right image with its regions, the MLL of the model, and truth minus model for
    the sharp and the best-sigma truth (red: the objective prefers the model's answer there)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = frame["img_r"][0].permute(1, 2, 0).numpy()
    m_model = maps["model"][0].numpy()
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 7.2))
    ax[0].imshow(img)
    ax[0].contour(regions, levels=[0.5, 1.5, 2.5, 3.5], colors=["w", "y", "c", "m"], linewidths=0.6)
    ax[0].set_title("right view; borders of road | sidewalk+terrain | objects | sky | occluded (magenta)", fontsize=8)
    im = ax[1].imshow(m_model, cmap="viridis", vmax=float(np.percentile(m_model, 99)))
    ax[1].set_title(f"MLL of the trained model: mean {m_model.mean():.3f}", fontsize=8)
    fig.colorbar(im, ax=ax[1], fraction=0.02)
    for a, key, what in ((ax[2], "truth", "sigma 0.01"), (ax[3], "truth_best_sigma", "each pixel's best sigma")):
        diff = maps[key][0].numpy() - m_model
        lim = float(np.percentile(np.abs(diff), 99)) or 1.0
        im = a.imshow(diff, vmin=-lim, vmax=lim, cmap="RdBu_r")
        a.set_title(
            f"truth ({what}) - model: red = the truth costs more ({100 * float((diff > 0).mean()):.0f} % of pixels; "
            f"mean {float(diff.mean()):+.3f})",
            fontsize=8,
        )
        fig.colorbar(im, ax=a, fraction=0.02)
    for a in ax:
        a.set_xticks([])
        a.set_yticks([])
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
