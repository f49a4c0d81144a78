"""`python -m bench.distill`: `bench/distill/run.py`."""

import sys

from .run import main

sys.exit(main())
