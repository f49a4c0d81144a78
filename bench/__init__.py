"""Benchmarks over the public API of planedepth_train, run from the repository root as
`python -m bench.<name>` (bench/out holds their results)."""
