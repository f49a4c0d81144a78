"""bench/eval: evaluation speed, `planedepth eval` / `export-gt` against the numpy reference
(`python -m bench.eval`)."""
