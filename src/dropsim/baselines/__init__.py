"""Baselines the benchmarks compare dropsim with (the paper's comparison methods)."""
