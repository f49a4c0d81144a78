"""bench/distill: accuracy of the self-distillation labels (`python -m bench.distill`)."""
