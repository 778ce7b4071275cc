"""Benchmarks for `make bench`: every figure is a ratio against a reference measured in the same run."""
