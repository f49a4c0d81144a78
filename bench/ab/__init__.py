"""bench/ab: A/B timing of two builds of the CLI (`python -m bench.ab`)."""
