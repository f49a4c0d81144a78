"""`python -m bench.video`: `bench/video/bench.py`."""

import sys

from .bench import main

sys.exit(main())
