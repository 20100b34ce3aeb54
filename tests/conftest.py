"""Shared test set-up: a non-interactive matplotlib backend, no background builds, and one
shared PB network."""

import os

import matplotlib
import pytest

# No background builds in the tests (several count the builds they make); the one test of
# them turns them on (tests/test_prefetch.py).
os.environ.setdefault("CX_BODYSIZE_PREFETCH", "0")

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def pb_net():
    """The paper's network (N = 90), built once for the session."""
    from cx_bodysize.pb import ParallaxNetwork

    return ParallaxNetwork()
