"""`python -m bench.eval`: `bench/eval/run.py`."""

import sys

from .run import main

sys.exit(main())
