"""bench/photos: peak memory and time of `planedepth infer` on large photos (`python -m bench.photos`)."""
