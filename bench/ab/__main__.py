"""`python -m bench.ab`: `bench/ab/cli_builds.py`."""

import sys

from .cli_builds import main

sys.exit(main())
