"""The opening's 20-seed tables on ROBOTIS OP3 (docs/bodies.md and docs/multiple_outputs.md),
held to the sweep tables they quote: docs/data/opening_bodies.csv, written by
``cx-bodysize sweep --file sweeps/opening_bodies.toml`` (the helmet given after 100
lintels), and docs/data/opening_bodies_removed.csv, by ``cx-bodysize sweep --file
sweeps/opening_bodies_removed.toml`` (taken away). Under ``-m slow`` a fresh run of one seed
gives its committed row.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
NEURONS = ("passes_upright", "passes_crouched")
PAGES = ("bodies.md", "multiple_outputs.md")
SWEEPS = {"opening_bodies": "given", "opening_bodies_removed": "removed"}


def _table(name: str) -> pd.DataFrame:
    return pd.read_csv(ROOT / "docs" / "data" / f"{name}.csv")


def _pct(x: float) -> str:
    return f"{100 * x:+.1f}%"


def table_rows(t: pd.DataFrame, removed: bool) -> list[str]:
    """The page's rows of one sweep: a figure per row, a column per neuron."""
    true = [t[f"true_clearance_m.{n}"] for n in NEURONS]
    assert all(c.nunique() == 1 for c in true)  # the physics' truth is the same in every run
    label = "without it" if removed else "with the helmet"
    rows = [f"| true clearance {label}, cm | " + " | ".join(f"{100 * c.iloc[0]:.1f}" for c in true)]
    end, before, adopt = [], [], []
    for n in NEURONS:
        e = t[f"error.{n}"]
        worst = e[e.abs().idxmax()]
        end.append(
            f"{int((e.abs() <= 0.1).sum())} / {len(t)} (median \\|error\\| "
            f"{100 * e.abs().median():.1f}%, worst {_pct(worst)})"
        )
        b = t[f"before_switch.error.{n}"]
        before.append(f"{int((b.abs() <= 0.1).sum())} / {len(t)}")
        a = t[f"approaches_to_adopt_{n.split('_')[1]}"]
        never, cell = int(a.isna().sum()), f"{int((a <= 60).sum())} / {len(t)} "
        if never:  # the median and the most of those that adopted it
            cell += f"(median {a.median():g} and at most {a.max():g} of the {a.notna().sum()}"
            adopt.append(cell + f" that did; never in {never})")
        else:
            adopt.append(cell + f"(median {a.median():g}, at most {a.max():g})")
    rows.append("| learned within 10% at the end, runs | " + " | ".join(end))
    rows.append("| learned within 10% just before the switch, runs | " + " | ".join(before))
    what = "removal" if removed else "helmet"
    rows.append(f"| {what} adopted within 60 approaches, runs | " + " | ".join(adopt))
    return [r + " |" for r in rows]


def meets(t: pd.DataFrame) -> bool:
    """The issue's criteria: each neuron within 10% of its true clearance in at least 90% of
    runs, and the helmet (or its removal) adopted within 60 approaches in at least 90%."""
    for n in NEURONS:
        if (t[f"error.{n}"].abs() <= 0.1).mean() < 0.9:
            return False
        if (t[f"approaches_to_adopt_{n.split('_')[1]}"] <= 60).mean() < 0.9:
            return False
    return True


@pytest.mark.parametrize("name", list(SWEEPS))
def test_the_pages_tables_are_the_sweeps(name):
    t = _table(name)
    assert sorted(t["seed"]) == list(range(400, 420)) and (t["status"] == "done").all()
    lintels = f"{100 * t['lintel_min_m'].iloc[0]:.0f} to {100 * t['lintel_max_m'].iloc[0]:.0f} cm"
    assert t["lintel_min_m"].nunique() == 1 and t["lintel_max_m"].nunique() == 1
    for page in PAGES:
        text = (ROOT / "docs" / page).read_text(encoding="utf-8")
        for row in table_rows(t, SWEEPS[name] == "removed"):
            assert row in text, (page, row)
        prose = " ".join(text.split())
        assert f"sweeps/{name}.toml" in prose and f"docs/data/{name}.csv" in prose, page
        assert f"lintels {lintels}" in prose, (page, lintels)


def test_the_pages_say_whether_op3_meets_the_criteria():
    verdicts = {
        "given": "With the helmet given, OP3 {} the issue's criteria",
        "removed": "With the helmet taken away, OP3 {} the issue's criteria",
    }
    for name, kind in SWEEPS.items():
        verdict = verdicts[kind].format("meets" if meets(_table(name)) else "misses")
        for page in PAGES:
            text = " ".join((ROOT / "docs" / page).read_text(encoding="utf-8").split())
            assert verdict in text, (page, verdict)


def _one_paragraph(page: str) -> str:
    text = (ROOT / "docs" / page).read_text(encoding="utf-8")
    i = text.index("With the helmet given, OP3")
    return " ".join(text[i : text.find("\n\n", i) % (len(text) + 1)].split())


def test_the_pages_say_which_seeds_fall_short_and_why():
    given, removed = _table("opening_bodies"), _table("opening_bodies_removed")
    up = removed["error.passes_upright"]
    (seed,) = removed.loc[up.abs() > 0.1, "seed"]
    never = removed.loc[removed["approaches_to_adopt_upright"].isna(), "seed"].tolist()
    crouched = removed["approaches_to_adopt_crouched"]
    # the crouched clearance learned with the helmet, against the bare one
    helmet = given["true_clearance_m.passes_crouched"].iloc[0]
    bare = removed["true_clearance_m.passes_crouched"].iloc[0]
    learned = (1 + removed["before_switch.error.passes_crouched"]) * helmet
    free = int((((learned - bare) / bare).abs() <= 0.1).sum())
    darwin = pd.read_csv(ROOT / "docs" / "data" / "opening_removed.csv")
    shares = [0.06 / bare, 0.06 / darwin["true_clearance_m.passes_crouched"].iloc[0]]
    claims = [
        f"the upright neuron of seed {seed} ends at {_pct(up.max())} and never comes within 10%",
        f"at the first approach in {int((crouched == 1).sum())} of 20 runs, in {free} of them",
        f"the 6 cm helmet is {100 * shares[0]:.0f}% of OP3's bare crouched clearance "
        f"({100 * shares[1]:.0f}% of Darwin-OP2's)",
    ]
    assert never == [seed]
    # the signs: below the truth after contacts (the helmet given), above after a removal
    for n in NEURONS:
        assert (given[f"error.{n}"] < 0).all() and (removed[f"error.{n}"] > 0).all(), n
    for page in PAGES:
        para = _one_paragraph(page)
        for claim in claims:
            assert claim in para, (page, claim)
        assert "errors have signs: below the true clearance after learning from contacts" in para


def test_bodies_md_names_darwins_lintels_beside_op3s():
    from robot_bridge.tasks.opening import OpeningConfig

    lo, hi = OpeningConfig().lintel_range_m
    text = (ROOT / "docs" / "bodies.md").read_text(encoding="utf-8")
    assert f"Darwin-OP2's are {100 * lo:.0f} to {100 * hi:.0f} cm" in " ".join(text.split())


@pytest.mark.slow
def test_a_fresh_seed_gives_its_committed_row(tmp_path):
    """Seed 400 on OP3, the helmet given, run now: the figures of its committed row."""
    from cx_bodysize.cli import main

    row = _table("opening_bodies").set_index("seed").loc[400]
    out = tmp_path / "run"
    args = ["opening", "--seed", "400", "--body", "robotis_op3", "--out", str(out)]
    assert main([*args, "--no-figures"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for n in NEURONS:
        for key in (f"true_clearance_m.{n}", f"learned_clearance_m.{n}", f"error.{n}"):
            group, name = key.split(".")
            assert s[group][name] == pytest.approx(float(row[key]), abs=1e-12), key
        o = n.split("_")[1]
        got, want = s[f"approaches_to_adopt_{o}"], row[f"approaches_to_adopt_{o}"]
        assert (got is None and math.isnan(want)) or got == want, o
    for key in ("trials", "attempts", "contacts", "lintel_min_m", "lintel_max_m"):
        assert s[key] == row[key], key
