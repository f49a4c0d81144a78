"""bench/mono: monocular / MS training runs and their scores (`python -m bench.mono`)."""
