"""bench/infer: inference speed and accuracy of the exported model variants (`python -m bench.infer`)."""
