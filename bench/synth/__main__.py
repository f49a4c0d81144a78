"""`python -m bench.synth`: `bench/synth/run.py`."""

import sys

from .run import main

sys.exit(main())
