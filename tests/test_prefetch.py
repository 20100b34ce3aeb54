"""Background builds (CompiledRunner.prefetch): the sizes a first estimate will need next
are built while it goes on, and give the same answers."""

from __future__ import annotations

import numpy as np
import pytest

from cx_bodysize.engine import compiled, select
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

pytestmark = pytest.mark.skipif(not select.compiler_available(), reason="no C++ compiler or make")
SMALL = ParallaxParams(n=8, gain_step=0.5)


def test_a_first_estimate_builds_the_small_batches_in_the_background(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "1")
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})
    net = ParallaxNetwork(SMALL, engine="standalone")
    net.estimate(0.6, 0.9)
    compiled.wait_for_prefetch(timeout=600)
    batches = sorted(
        compiled._read_manifest(b / "manifest.json")["spec"]["batch"]
        for b in compiled._builds(compiled.cache_dir())
    )
    assert batches == [1, 16, 256]
    before = compiled.builds_made()
    a, b = [0.5, 0.7, 0.9] * 10, [0.7, 0.9, 1.2] * 10  # 30 estimates: chunks of 16
    winners = net.run_batch(a, b).winner
    assert compiled.builds_made() == before  # built already
    reference = ParallaxNetwork(SMALL, engine="numpy").run_batch(a, b).winner
    assert np.array_equal(winners, reference)
    compiled.CompiledRunner.close_all()


def test_prefetch_is_off_when_asked(tmp_path, monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "0")
    spec = {"params": {"n": 8}, "batch": 16}
    assert compiled.CompiledRunner.prefetch("cx_bodysize.pb:build_network", spec) is False
