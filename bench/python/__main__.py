"""`python -m bench.python`: `bench/python/run.py`."""

import sys

from .run import main

sys.exit(main())
