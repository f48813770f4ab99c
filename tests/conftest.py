"""Test-wide settings: hypothesis runs derandomized, so `make test` is reproducible in CI
(a failing example is then found again on every run, not by chance)."""

from hypothesis import settings

settings.register_profile("mm_drake", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("mm_drake")
