"""`python -m bench.learn`: `bench/learn/run.py`."""

import sys

from .run import main

sys.exit(main())
