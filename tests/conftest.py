"""Test-wide settings: hypothesis runs derandomized, so `make test` is reproducible in CI
(a failing example is then found again on every run, not by chance); a fixture that fails a
test on any Drake warning."""

import logging
import warnings

import pytest
from hypothesis import settings

settings.register_profile("mm_drake", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("mm_drake")


@pytest.fixture
def no_drake_warnings(caplog):
    """Fails the test on any Drake log record at WARNING or above, or any Python warning."""
    caplog.set_level(logging.WARNING, logger="drake")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield
    bad = [r for r in caplog.records if r.name.startswith("drake") and r.levelno >= logging.WARNING]
    assert not bad, [r.getMessage() for r in bad]


SHORT_RUN = ["--duration", "0.15", "--set", "disturbance.start_s=0.01", "--no-html", "--quiet"]
"""``mm-drake run disturbance`` options for a 0.15 s free-space hold pushed from 0.01 s."""


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    """(exit status, folder) of one nominal short run written by ``mm-drake run`` (SHORT_RUN);
    tests copy the folder before they change it."""
    from mm_drake.cli import main

    out = tmp_path_factory.mktemp("short_run") / "nominal"
    return main(["run", "disturbance", *SHORT_RUN, "--out", str(out)]), out
