"""Benchmarks: ``finken bench NAME`` measures and prints JSON."""
