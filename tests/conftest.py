"""Shared test set-up: a non-interactive matplotlib backend and one shared PB network."""

import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def pb_net():
    """The paper's network (N = 90), built once for the session."""
    from cx_bodysize.pb import ParallaxNetwork

    return ParallaxNetwork()
