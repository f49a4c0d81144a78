"""bench/synth: speed of the synthetic world's generator (`python -m bench.synth`)."""
