"""`python -m bench.photos`: `bench/photos/bench.py`."""

import sys

from .bench import main

sys.exit(main())
