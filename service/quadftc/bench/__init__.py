"""Benchmarks: each module has run(quick=False) -> dict (median, p99 and ratios against a baseline)."""
