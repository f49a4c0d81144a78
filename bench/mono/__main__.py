"""`python -m bench.mono`: `bench/mono/run.py`."""

import sys

from .run import main

sys.exit(main())
