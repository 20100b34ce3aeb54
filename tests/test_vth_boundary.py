"""The V_th-to-boundary table of docs/model.md (``benchmarks/vth_boundary.py``).

It catches a table or a page that drifts from the network: a change to the decision
neuron, its drive or the PB that moves the boundary, or engines that disagree.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    return load_script("benchmarks/vth_boundary.py")


def _table() -> dict[float, dict]:
    with (ROOT / "docs" / "data" / "vth_boundary.csv").open() as f:
        return {float(r["v_th_mV"]): r for r in csv.DictReader(f)}


@pytest.mark.parametrize("v_th", [0.5, 1.5, 3.0, 4.0])
def test_the_committed_table_is_what_the_network_gives_now(v_th):
    from cx_bodysize.model import BodySizeModel

    row = _table()[v_th]
    k = BodySizeModel(seed=0).boundary_k(v_th)
    assert k == pytest.approx(float(row["boundary_k_compiled"]), abs=1e-9)
    assert float(row["boundary_k_runtime"]) == float(row["boundary_k_compiled"])


def test_the_page_quotes_the_table():
    page = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    m = re.search(r"the boundary is at\s+k = ([\d., \n]+) for V_th =\s+([\d., \n]+) mV", page)
    assert m, "docs/model.md no longer quotes the boundary table"
    ks = [float(x) for x in m.group(1).replace("\n", " ").split(",")]
    vs = [float(x) for x in m.group(2).replace("\n", " ").split(",")]
    table = _table()
    assert [float(table[v]["boundary_k_compiled"]) for v in vs] == ks


def test_the_boundary_net_current_is_below_the_step_threshold_from_rest():
    """V_th is no plain current threshold (docs/model.md): a model where it were would have
    the net current at the boundary equal to the step threshold at every V_th."""
    from cx_bodysize.model import BodySizeModel

    threshold = _bench().step_threshold(BodySizeModel().decision_params)
    nets = [
        float(r["net_current_mV_ms"])
        for r in _table().values()
        if math.isfinite(float(r["net_current_mV_ms"]))
    ]
    assert threshold == pytest.approx(0.747, abs=2e-3)
    assert max(nets) < threshold and nets[-1] < nets[0]


def test_the_pages_current_figures_are_the_tables():
    page = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    table = _table()
    for v, col, quoted in (
        (0.5, "net_current_mV_ms", "0.63 mV/ms at V_th = 0.5 mV"),
        (3.0, "net_current_mV_ms", "0.47 at 3 mV"),
        (4.5, "net_current_mV_ms", "0.32 at 4.5 mV"),
        (3.0, "total_current_mV_ms", "V_th = 3 mV is\n-0.03 mV/ms"),
    ):
        assert quoted in page, quoted
        number = float(re.search(r"-?\d+\.\d+", quoted).group())
        assert round(float(table[v][col]), 2) == number, (v, col)


def test_the_mechanism_is_the_hyperpolarisation_before_the_drive():
    """The explanation of docs/model.md, checked under current clamp: I_A alone for the
    40 ms before the winner fires, then the net current; the same net current stepped on
    from rest does not fire. A wrong explanation (the neuron fires on the net current
    alone) would fire both or neither."""
    import numpy as np

    from cx_bodysize.neurons import class_2, current_clamp

    def fires(pre: float, net: float) -> bool:
        drive = lambda t: np.where(t < 40.0, -pre, net)  # noqa: E731
        return len(current_clamp(class_2, drive, 75.0, 0.2)) > 0

    assert fires(3.0, 0.47) and not fires(0.0, 0.47)
    assert fires(4.5, 0.32) and not fires(0.0, 0.32)


def test_the_size_cue_table_is_the_two_sweeps():
    """docs/model.md's table with and without the image-size cue, from its two sweeps."""
    import pandas as pd

    page = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    cue = pd.read_csv(ROOT / "docs" / "data" / "reach.csv")
    none = pd.read_csv(ROOT / "docs" / "data" / "no_size_cue.csv")
    seeds = sorted(set(none["seed"]))
    cue = cue[cue["seed"].isin(seeds) & cue["tool_length_m"].isin([0.0, 0.12])]
    for label, t in (("image size", cue), ("none", none)):
        for tool, g in t.groupby("tool_length_m"):
            e = g["learned_reach_error"].abs()
            row = (
                f"| {100 * tool:.0f} cm | {label} | {(e <= 0.1).mean():.0%} | {e.median():.1%} | "
                f"{g['trials'].median():.0f} | {g['attempts'].median():.0f} |"
            )
            assert row in page, row
