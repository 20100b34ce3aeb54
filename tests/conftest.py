"""Shared test set-up: a non-interactive matplotlib backend, no background builds, one
shared PB network, and :func:`load_script` (``from conftest import load_script``)."""

import importlib.util
import os
from pathlib import Path

import matplotlib
import pytest

# No background builds in the tests (several count the builds they make); the one test of
# them turns them on (tests/test_prefetch.py).
os.environ.setdefault("CX_BODYSIZE_PREFETCH", "0")

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]


def load_script(path: str, name: str | None = None):
    """A script of this checkout (``benchmarks/pb_scales.py``, ``docs/generate.py``: files,
    not a package), loaded as a module of its own."""
    spec = importlib.util.spec_from_file_location(name or Path(path).stem, ROOT / path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def pb_net():
    """The paper's network (N = 90), built once for the session."""
    from cx_bodysize.pb import ParallaxNetwork

    return ParallaxNetwork()


@pytest.fixture(autouse=True)
def _registries_as_they_were():
    """Experiments and engines a test registers are gone after it: `reproduce` runs every
    registered experiment, so one left by an earlier test would run in a later one."""
    from cx_bodysize import experiment
    from cx_bodysize.engine import select

    experiment.experiments()  # the built-in ones and plug-ins first: they stay
    experiments, engines = dict(experiment._REGISTRY), dict(select.ALL_ENGINES)
    yield
    experiment._REGISTRY.clear()
    experiment._REGISTRY.update(experiments)
    select.ALL_ENGINES.clear()
    select.ALL_ENGINES.update(engines)
