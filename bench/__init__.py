"""Benchmarks: each ``bench_*.py`` measures something beside a peer in the same run (``make bench``)."""
