"""Benchmarks that print figures (``gs bench``); speed targets live here, not in tests."""
