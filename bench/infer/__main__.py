"""`python -m bench.infer`: `bench/infer/bench.py`."""

import sys

from .bench import main

sys.exit(main())
