"""Training curves PNG (RUN_DIR/curves.png) from the CSV log."""

from __future__ import annotations

from pathlib import Path

from .logging_utils import read_csv


def plot_curves(run_dir: Path) -> Path | None:
    """Loss terms and validation Abs Rel against the step; None when there is nothing to plot."""
    csv_path = run_dir / "log.csv"
    if not csv_path.is_file():
        return None
    rows = read_csv(csv_path)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, av) = plt.subplots(1, 2, figsize=(10, 3.5))
    for key in ("total", "mll", "l1", "pc", "smooth"):
        pts = [(float(r["step"]), float(r[key])) for r in rows if r.get(key)]
        if pts:
            ax.plot(*zip(*pts), label=key)
    ax.set_xlabel("step")
    ax.set_title("training losses")
    ax.legend()
    val = [(float(r["step"]), float(r["val_abs_rel"])) for r in rows if r.get("val_abs_rel")]
    if val:
        av.plot(*zip(*val), marker="o")
    av.set_xlabel("step")
    av.set_title("validation Abs Rel")
    fig.tight_layout()
    out = run_dir / "curves.png"
    tmp = run_dir / "curves.tmp.png"
    fig.savefig(tmp, dpi=80)
    plt.close(fig)
    tmp.replace(out)
    return out
