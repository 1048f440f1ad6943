"""Reports of finished runs: Table A1, rliable aggregates, curves and adaptation latency
(`python -m pixel_fans.report`)."""
