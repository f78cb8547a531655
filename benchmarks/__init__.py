"""Benchmarks: each bench_*.py module has run() -> list of result lines; ratios, not timings."""
