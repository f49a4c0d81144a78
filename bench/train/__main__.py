"""`python -m bench.train`: `bench/train/run.py`."""

import sys

from .run import main

sys.exit(main())
