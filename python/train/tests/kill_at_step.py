"""`python kill_at_step.py N ARGS...`: `planedepth_train.train.main(ARGS)` with a step hook that
SIGKILLs the process right after optimiser step N (the resume tests interrupt a run at a known
step this way; the trainer itself knows nothing of it)."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

from planedepth_train.train import main


def kill_after(step: int) -> Callable[[int], None]:
    def hook(done: int) -> None:
        if done == step:
            os.kill(os.getpid(), signal.SIGKILL)

    return hook


if __name__ == "__main__":
    sys.exit(main(sys.argv[2:], after_step=kill_after(int(sys.argv[1]))))
