"""The PB current scales of docs/model.md ("From weights to currents") against a fresh run.

The table and its sentences are written by ``python benchmarks/pb_scales.py --write``.
These tests catch a page that drifts from the network: a change to the PB network, its
neuron or its scales that moves a figure the page quotes, or a figure typed by hand.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "model.md"


def _bench():
    return load_script("benchmarks/pb_scales.py")


def _page() -> str:
    return PAGE.read_text(encoding="utf-8")


def test_the_default_rows_and_sentences_are_a_fresh_run():
    """Every row of the default scales (bold), and the sentences around the table, as a
    fresh run of the default network gives them (about 1 s on a built network)."""
    bench = _bench()
    page = bench.page_block(_page())
    default = bench.rows(only_default=True)
    assert default, "no default rows"
    for name, value, score in default:
        line = bench.row_line(name, value, score)
        assert line in page, (
            f"docs/model.md has no row {line!r}: run benchmarks/pb_scales.py --write"
        )
    fresh = bench.block(default)
    for line in (fresh[1], fresh[-2]):  # what was run; the window and dt
        if line.startswith("The decision window"):
            # its dt clause is of the dt rows: compare the part the default rows give
            line = line.split(" The fraction")[0]
        assert line in "\n".join(page), f"docs/model.md does not say {line!r}"


@pytest.mark.slow
def test_the_whole_table_is_a_fresh_run():
    """The generated part of docs/model.md equals a fresh run of every candidate (one
    network build per candidate on a new machine: minutes; seconds once built)."""
    bench = _bench()
    assert bench.page_block(_page()) == bench.block(bench.rows()), (
        "docs/model.md's PB-scales table differs from `python benchmarks/pb_scales.py`: "
        "run it with --write"
    )


def test_the_scales_and_the_margin_quoted_are_the_codes():
    """The scales table and the smallest-margin sentence above the generated table are
    the defaults of ``ParallaxParams`` and the accuracy grid (catches a changed default
    that the prose still quotes)."""
    from cx_bodysize.accuracy import AccuracyConfig
    from cx_bodysize.neurons import class_2
    from cx_bodysize.pb import ParallaxParams

    p, grid = ParallaxParams(), AccuracyConfig(n=240)
    page = " ".join(_page().split())
    for row in (
        f"| `input_scale` S | {p.input_scale:g} mV/ms |",
        f"| `layer1_offset` | {p.layer1_offset:+g} mV/ms | added to layer 1's class-2 bias of "
        f"{class_2.bias:g} mV/ms |",
        f"| `weight_unit` | {p.weight_unit:g} mV/ms |",
        f"| `tau_syn_ms` | {p.tau_syn_ms:g} ms |",
    ):
        assert row in page, row
    margin = math.sin(math.radians(grid.alpha_lo_deg)) / grid.k_hi  # sin(beta - alpha)
    step = p.gain_step * margin  # in units of S
    sentence = (
        f"alpha = {grid.alpha_lo_deg:g} deg and k = {grid.k_hi:g} give sin(beta - alpha) = "
        f"{margin:.3f}, so neighbouring layer-1 neurons differ by only {step:.4f} S. "
        f"S = {p.input_scale:g} mV/ms makes that {p.input_scale * step:.2f} mV/ms"
    )
    assert sentence in page, sentence
    coarse = ParallaxParams(n=46, gain_step=0.1)
    m = re.search(
        r"With N = (\d+) and a gain step of ([\d.]+) the network covers k from (\d+) to ([\d.]+)",
        page,
    )
    assert m, "docs/model.md no longer states the coarse network"
    assert (int(m[1]), float(m[2])) == (coarse.n, coarse.gain_step)
    assert float(m[3]) == coarse.gains[0] and float(m[4]) == pytest.approx(coarse.gains[-1])
