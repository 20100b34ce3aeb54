"""The opening's 20-seed table on Hello Robot Stretch (docs/multiple_outputs.md and
docs/bodies.md), held to the sweep it quotes: docs/data/opening_stretch.csv, written by
``cx-bodysize sweep --file sweeps/opening_stretch.toml`` (the helmet given after 100
lintels). Stretch has the upright neuron only."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("bodies.md", "multiple_outputs.md")
N = "passes_upright"


def _table() -> pd.DataFrame:
    return pd.read_csv(ROOT / "docs" / "data" / "opening_stretch.csv")


def _pct(x: float) -> str:
    return f"{100 * x:+.1f}%"


def table_rows(t: pd.DataFrame) -> list[str]:
    """The page's rows: a figure per row, the one neuron's column."""
    true = t[f"true_clearance_m.{N}"]
    assert true.nunique() == 1  # the physics' truth is the same in every run
    e, b = t[f"error.{N}"], t[f"before_switch.error.{N}"]
    cm = 100 * (t[f"learned_clearance_m.{N}"] - true)
    a = t["approaches_to_adopt_upright"]
    rows = [
        f"| true clearance with the helmet, cm | {100 * true.iloc[0]:.1f} |",
        f"| learned within 10% at the end, runs | {int((e.abs() <= 0.1).sum())} / {len(t)} "
        f"(median \\|error\\| {100 * e.abs().median():.1f}%, worst {_pct(e[e.abs().idxmax()])}) |",
        f"| learned minus true at the end, cm | {cm.min():+.1f} to {cm.max():+.1f} |",
        f"| learned within 10% just before the switch, runs | {int((b.abs() <= 0.1).sum())} "
        f"/ {len(t)} |",
        f"| helmet adopted within 60 approaches, runs | {int((a <= 60).sum())} / {len(t)} "
        f"(median {a.median():g}, at most {a.max():g}) |",
    ]
    return rows


def meets(t: pd.DataFrame) -> bool:
    """The issue's criteria for the one neuron."""
    e, a = t[f"error.{N}"], t["approaches_to_adopt_upright"]
    return (e.abs() <= 0.1).mean() >= 0.9 and (a <= 60).mean() >= 0.9


def _prose(page: str) -> str:
    return " ".join((ROOT / "docs" / page).read_text(encoding="utf-8").split())


def test_the_pages_table_is_the_sweep():
    t = _table()
    assert sorted(t["seed"]) == list(range(400, 420)) and (t["status"] == "done").all()
    assert t["lintel_min_m"].nunique() == 1 and t["lintel_max_m"].nunique() == 1
    lintels = f"{100 * t['lintel_min_m'].iloc[0]:.0f} to {100 * t['lintel_max_m'].iloc[0]:.0f} cm"
    for page in PAGES:
        text = (ROOT / "docs" / page).read_text(encoding="utf-8")
        for row in table_rows(t):
            assert row in text, (page, row)
        prose = _prose(page)
        assert "sweeps/opening_stretch.toml" in prose and "docs/data/opening_stretch.csv" in prose
        assert f"lintels {lintels}" in prose, (page, lintels)
        assert "tuning seed 0" in prose, page


def test_the_pages_say_whether_stretch_meets_the_criteria_and_why_it_is_easy():
    from cx_bodysize.model import MultiOutputModel
    from cx_bodysize.output import DecisionParams
    from robot_bridge.experiments.opening import learned_clearances
    from robot_bridge.tasks.opening import OpeningConfig

    t = _table()
    verdict = f"Stretch {'meets' if meets(t) else 'misses'} the issue's criteria"
    true = t[f"true_clearance_m.{N}"].iloc[0]
    c = OpeningConfig(body="hello_robot_stretch")
    innate = MultiOutputModel((N,), decision_params=DecisionParams(prefers="far"))
    foot = learned_clearances(innate, c)[N]
    claims = [
        verdict,
        f"the untrained neuron's clearance, {100 * foot:.1f} cm, is {_pct((foot - true) / true)} "
        "of the helmeted one",
        f"10% of {100 * true:.1f} cm is {10 * true:.1f} cm",
    ]
    for page in PAGES:
        prose = _prose(page)
        for claim in claims:
            assert claim in prose, (page, claim)


def test_the_pages_say_stretch_has_only_the_upright_neuron():
    line = (
        "Stretch has only the upright neuron: it cannot lower itself (its lift moves the arm "
        "up and down the mast, not the head on top of it), so asking for `passes_crouched` "
        "on it is refused in one line."
    )
    for page in PAGES:
        assert line in _prose(page), page


def test_the_tall_helmet_table_and_its_verdict_are_the_sweep():
    """The 20 cm helmet's table (docs/data/opening_stretch_tall.csv, a helmet taller than the
    tolerance, so that adoption is a test): rows, verdict and the sign of every error;
    catches a page left from another run, and a claim of "below" that the data do not bear."""
    t = pd.read_csv(ROOT / "docs" / "data" / "opening_stretch_tall.csv")
    sweep = (ROOT / "sweeps" / "opening_stretch_tall.toml").read_text(encoding="utf-8")
    assert "switch_head_extension_m = 0.20" in sweep
    assert sorted(t["seed"]) == list(range(400, 420)) and (t["status"] == "done").all()
    page = (ROOT / "docs" / "multiple_outputs.md").read_text(encoding="utf-8")
    for row in table_rows(t):
        assert row in page, row
    prose = _prose("multiple_outputs.md")
    a = t["approaches_to_adopt_upright"]
    verdict = "meets the criteria too" if meets(t) else "misses the criteria"
    assert f"With the tall helmet Stretch {verdict}" in prose
    assert (
        f"{int((a <= 60).sum())} of 20 runs within 60 approaches, the slowest at {a.max():g}"
        in prose
    )
    cm = 100 * (t[f"learned_clearance_m.{N}"] - t[f"true_clearance_m.{N}"])
    assert (cm < 0).all()
    assert f"by {-cm.max():.1f} to {-cm.min():.1f} cm" in prose
