"""`python -m bench.video`: video inputs of `planedepth infer` against the same frames as PNG files."""
