"""Calibration self-checks (hand-eye consistency across views)."""
