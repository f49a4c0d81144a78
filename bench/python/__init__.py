"""bench/python: the Python package `planedepth` against the CLI on the same frames."""
