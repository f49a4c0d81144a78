"""bench/train: training step speed: reference against fast path (`python -m bench.train`)."""
