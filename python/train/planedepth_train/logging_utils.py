"""Run logs: a CSV of every logged step (TensorBoard too when it is installed)."""

from __future__ import annotations

import csv
import logging
import os
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

FIELDS = [
    "step",
    "epoch",
    "lr",
    "total",
    "mll",
    "l1",
    "pc",
    "smooth",
    "sd",
    "mask_r",
    "mono_mll",
    "stereo_total",
    "automask_frac",
    "val_abs_rel",
    "sec_per_step",
]


class CsvLog:
    """Append-only CSV in RUN_DIR/log.csv; on resume, rows after the resumed step are dropped
    (they belong to steps that a kill lost and that will be redone)."""

    def __init__(self, run_dir: Path, resume_step: int | None = None) -> None:
        self.path = run_dir / "log.csv"
        if resume_step is not None and self.path.is_file():
            rows = read_csv(self.path)
            keep = [r for r in rows if int(float(r["step"])) <= resume_step]
            self._write_all(keep)
        elif not self.path.is_file() or resume_step is None:
            self._write_all([])
        self.tb = _tensorboard(run_dir)

    def _write_all(self, rows: list[dict[str, str]]) -> None:
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS)
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)

    def write(self, row: dict[str, float]) -> None:
        """Append one row (unknown keys are ignored, missing ones left empty)."""
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore").writerow(row)
        if self.tb is not None:
            for k, v in row.items():
                if k != "step" and v is not None and v == v:
                    self.tb.add_scalar(k, v, int(row["step"]))

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()


def read_csv(path: Path) -> list[dict[str, str]]:
    """All rows of a log CSV."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _tensorboard(run_dir: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except Exception:  # tensorboard not installed: CSV only
        return None
    return SummaryWriter(str(run_dir / "tb"))
