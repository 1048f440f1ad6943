"""Sweeps: many training runs on Ray, their results kept small (`python -m pixel_fans.sweep`)."""
