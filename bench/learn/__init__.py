"""bench/learn: the learning benchmark: train, export, evaluate, tables (`python -m bench.learn`)."""
