"""Shared fixtures: small prepared packings, built once per session.

Hypothesis profiles: by default the property tests draw new examples on
every run (they explore); ``HYPOTHESIS_PROFILE=ci`` (set by .ci/run) draws
the same examples every time, so that CI does not pass or fail by chance.
"""
import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

import pwl


@pytest.fixture(scope="session")
def packing30():
    return pwl.prepare(30, seed=3)


@pytest.fixture(scope="session")
def packing50():
    return pwl.prepare(50, seed=1)
