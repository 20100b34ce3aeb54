"""docs/multiple_outputs.md's opening tables, held to the sweep tables they quote.

It catches a page whose figures drift from the committed runs (docs/data/opening*.csv);
tests/test_opening.py checks the runs themselves.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
NEURONS = ("passes_upright", "passes_crouched")


def _cells(t: pd.DataFrame, after: bool) -> list[str]:
    out = []
    for n in NEURONS:
        e = t[f"error.{n}"]
        worst = e.abs().idxmax()
        sign = "+" if after else ""
        out.append(
            f"{int((e.abs() <= 0.1).sum())} / {len(t)} (mean {sign}{100 * e.mean():.1f}%, "
            f"worst {sign}{100 * e[worst]:.1f}%)"
        )
    return out


@pytest.mark.parametrize("name, removed", [("opening", False), ("opening_removed", True)])
def test_the_pages_tables_are_the_sweeps(name, removed):
    page = (ROOT / "docs" / "multiple_outputs.md").read_text(encoding="utf-8")
    t = pd.read_csv(ROOT / "docs" / "data" / f"{name}.csv")
    assert sorted(t["seed"]) == list(range(100, 120))
    up, cr = _cells(t, removed)
    assert f"| {up} | {cr} |" in page, (up, cr)
    for n in NEURONS:
        a = t[f"approaches_to_adopt_{n.split('_')[1]}"]
        assert f"{int((a <= 60).sum())} / 20 (median {a.median():g}, at most {a.max():g})" in page
    true = [f"{100 * t[f'true_clearance_m.{n}'].iloc[0]:.1f}" for n in NEURONS]
    assert f"| {true[0]} | {true[1]} |" in page


def test_the_removal_tables_one_run_outside_is_named_as_the_table_says():
    """docs/multiple_outputs.md names the one run of opening_removed.csv outside 10% and
    unadopted upright, with its V_th against the others' and its error: from the table."""
    page = " ".join((ROOT / "docs" / "multiple_outputs.md").read_text(encoding="utf-8").split())
    t = pd.read_csv(ROOT / "docs" / "data" / "opening_removed.csv")
    e, a = t["error.passes_upright"], t["approaches_to_adopt_upright"]
    outside = t[(e.abs() > 0.1) | a.isna() | (a > 60)]
    assert len(outside) == 1, outside["seed"].tolist()
    row = outside.iloc[0]
    v_th = t["v_th_final.passes_upright"].round(6)
    others = v_th.drop(outside.index)
    assert v_th[outside.index[0]] > others.max()  # the highest V_th of the runs
    sentence = (
        f"The one run outside both rows is seed {int(row['seed'])}: its upright neuron ended "
        f"with the highest V_th of the {len(t)} ({row['v_th_final.passes_upright']:.1f} mV; "
        f"the others {others.min():.1f} to {others.max():.1f} mV), "
        f"{100 * row['error.passes_upright']:.1f}% over the clearance"
    )
    assert sentence in page, sentence
