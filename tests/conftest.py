"""Property tests draw the same examples on every run (a failure is reproducible, and CI does not
flake on a rare draw); run ``pytest --hypothesis-profile=explore`` to search afresh."""

from hypothesis import settings

settings.register_profile("gs", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=1000)
settings.load_profile("gs")
