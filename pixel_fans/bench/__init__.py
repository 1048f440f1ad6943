"""Benchmarks: `python -m pixel_fans.bench.<name>`; each prints what it measured."""
