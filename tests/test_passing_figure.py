"""docs/img/passing_three_tasks.png and its sentences in docs/multiple_outputs.md, held to
the sweep tables they come from (docs/data/opening.csv, gap_robot.csv, gap.csv).

The pooled curves are the report modules' that ``docs/generate.py`` draws the figure with
(`pooled_opening_curves` and `passing_figure` of ``robot_bridge.experiments.opening_report``,
`pooled_gap_curves` of ``gap_robot_report``, `fly_limits_mm` and `pooled_fly_curves` of
``cx_bodysize.fly.report``); the checks would fail with the columns mixed up (attempts for
contacts, one pass for the other) or the limits taken from the wrong column.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cx_bodysize.fly.report import fly_limits_mm, pooled_fly_curves
from robot_bridge.experiments.gap_robot_report import pooled_gap_curves
from robot_bridge.experiments.opening_report import passing_figure, pooled_opening_curves

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"


@pytest.fixture(scope="module")
def opening():
    return pooled_opening_curves(pd.read_csv(DATA / "opening.csv"))


def _cm(h: float) -> str:
    return f"{100 * h:.0f}"


def test_the_opening_curves_are_the_tables_counts(opening):
    t = pd.read_csv(DATA / "opening.csv")
    h = opening["heights_m"]
    assert sorted(t["seed"]) == list(range(100, 120)) and opening["runs"] == 20
    assert np.all(np.diff(h) > 0) and np.all(opening["approaches"] == 20)  # one per seed
    up, cr = opening["upright"], opening["crouched"]
    # The true clearances are the table's, the crouched one below the upright one.
    assert up["true_clearance_m"] == t["true_clearance_m.passes_upright"].iloc[0]
    assert cr["true_clearance_m"] == t["true_clearance_m.passes_crouched"].iloc[0]
    assert cr["true_clearance_m"] < up["true_clearance_m"]
    # Far below the crouched clearance nothing passes; far above the upright one everything
    # passes upright, without contact.
    low = h < cr["true_clearance_m"] - 0.03
    high = h > up["true_clearance_m"] + 0.01
    assert low.sum() >= 3 and high.sum() >= 3
    assert np.all(up["attempt"][low] == 0) and np.all(cr["attempt"][low] == 0)
    assert np.all(up["attempt"][high] >= 0.95) and np.all(up["contact"][high] == 0)
    # One pass per approach at most; a contact is a pass that touched, and the physics
    # never touches above a pass's true clearance.
    assert np.all(up["attempt"] + cr["attempt"] <= 1)
    for p in (up, cr):
        assert np.all(p["contact"] <= p["attempt"])
        assert np.all(p["contact"][h >= p["true_clearance_m"]] == 0)
    # The pooled fractions are the per-seed counts summed, divided by the approaches.
    for o in ("upright", "crouched"):
        for i, mm in enumerate(np.rint(1000 * h).astype(int)):
            assert opening[o]["attempt"][i] * 20 == t[f"attempts_{o}_by_mm.{mm}"].sum()


def test_the_gap_curves_and_the_flys_limits():
    t = pd.read_csv(DATA / "gap_robot.csv")
    p = pooled_gap_curves(t)[0.97]  # the default stride (GapRobotConfig)
    stride = t.loc[t["stride_reach_fraction"] == 0.97, "true_stride_m"].median()
    w = p["widths_m"]
    assert np.all(p["attempt"][w < 0.8 * stride] == 1)
    assert np.all(p["attempt"][w > 1.2 * stride] == 0)
    assert np.all(p["failure"] <= p["attempt"])
    limits = fly_limits_mm(pd.read_csv(DATA / "gap.csv"))
    assert 3.5 < limits["light_small"] < limits["light_large"] < 5.5  # mm, the larger fly's


def test_the_pages_sentence_is_the_tables(opening):
    page = " ".join((ROOT / "docs" / "multiple_outputs.md").read_text(encoding="utf-8").split())
    assert "](img/passing_three_tasks.png)" in page
    h, n = opening["heights_m"], int(opening["approaches"][0])
    either = opening["upright"]["attempt"] + opening["crouched"]["attempt"]
    none = np.flatnonzero(either == 0)
    every = np.flatnonzero(either == 1)
    upright = np.flatnonzero(opening["upright"]["attempt"] == 1)
    # A run of heights from the bottom, and runs to the top of the test.
    assert list(none) == list(range(none.size)) and none.size >= 2
    assert every[-1] == h.size - 1 and list(every) == list(range(every[0], h.size))
    assert list(upright) == list(range(upright[0], h.size))
    contacts = []
    for o in ("crouched", "upright"):
        p = opening[o]
        at = np.flatnonzero(p["contact"] > 0)
        assert np.all(p["true_clearance_m"] - h[at] < 0.03), o
        hs = " and ".join(_cm(x) for x in h[at])
        ns = " and ".join(f"{round(n * c)}" for c in p["contact"][at])
        contacts.append(f"{o} at {hs} cm in {ns} of {n}")
    sentence = (
        f"none of the lintels from {_cm(h[none[0]])} to {_cm(h[none[-1]])} cm and under every "
        f"one from {_cm(h[every[0]])} cm up, upright under every one from {_cm(h[upright[0]])} "
        f"cm; every contact came less than 3 cm below the true clearance of the pass it chose "
        f"({contacts[0]} approaches; {contacts[1]})"
    )
    assert sentence in page, sentence


def test_the_flys_curves_are_its_tables_counts():
    """The fly's panel, pooled over docs/data/gap.csv: every fly attempts the narrowest gaps
    and none the widest, failures are attempts that fell (rare well inside the limit, all a
    millimetre beyond it), the larger fly attempts at least
    as often at every width, and the pooled fractions are the counts summed over the seeds;
    catches attempts and failures swapped, or the two sizes."""
    t = pd.read_csv(DATA / "gap.csv")
    flies = pooled_fly_curves(t)
    small, large = flies["light_small"], flies["light_large"]
    limits = fly_limits_mm(t)
    for name, c in flies.items():
        g = c["gaps_mm"]
        assert c["runs"] == 20
        assert np.all(c["failure"] <= c["attempt"])
        assert np.all(c["attempt"][g <= 0.5 * limits[name]] > 0.95), name
        assert np.all(c["attempt"][g >= 2 * limits[name]] < 0.05), name
        # crossing is a chance below the limit, and none a millimetre beyond it
        assert np.all(c["failure"][g < limits[name] - 0.5] < 0.01), name
        assert np.all(c["failure"][g >= limits[name] + 1] == c["attempt"][g >= limits[name] + 1])
    assert np.all(large["attempt"] >= small["attempt"] - 1e-12)
    n = t["conditions.light_small.approaches_per_gap"].sum()
    um = int(round(1000 * small["gaps_mm"][3]))
    assert small["attempt"][3] * n == t[f"conditions.light_small.attempts_by_um.{um}"].sum()


def test_the_figure_is_drawn_from_the_tables(tmp_path):
    path = tmp_path / "passing.png"
    passing_figure(
        pd.read_csv(DATA / "gap.csv"),
        pd.read_csv(DATA / "gap_robot.csv"),
        pd.read_csv(DATA / "opening.csv"),
        path,
        0.97,
    )
    assert path.stat().st_size > 10_000
