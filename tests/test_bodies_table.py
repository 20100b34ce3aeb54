"""docs/bodies.md's 20-seed table, held to the sweep tables it quotes (docs/data/bodies.csv,
written by ``cx-bodysize sweep --file sweeps/bodies.toml``, and docs/data/bodies_stretch.csv,
by ``cx-bodysize sweep --file sweeps/bodies_stretch.toml``), and the issue's criteria on it."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TITLES = {
    "darwin_op2": "ROBOTIS Darwin-OP2",
    "robotis_op3": "ROBOTIS OP3",
    "hello_robot_stretch": "Hello Robot Stretch",
}


def table_rows(t: pd.DataFrame) -> list[str]:
    """The page's rows: one per body and tool, sorted by the true reach."""
    rows = []
    groups = sorted(
        t.groupby(["body", "tool_length_m"]), key=lambda g: g[1]["true_reach_m"].iloc[0]
    )
    for (body, tool), g in groups:
        e = g["learned_reach_error"]
        rows.append(
            f"| {TITLES[body]} | {100 * tool:.0f} cm | {g['true_reach_m'].iloc[0]:.3f} | "
            f"{int((e.abs() <= 0.1).sum())} / {len(g)} | {100 * e.abs().median():.1f}% | "
            f"{100 * e.abs().max():.1f}% | {g['v_th_final'].median():.2f} | "
            f"{g['attempts'].median():g} |"
        )
    return rows


def _table() -> pd.DataFrame:
    import tomllib

    data = ROOT / "docs" / "data"
    stretch = pd.read_csv(data / "bodies_stretch.csv")
    # its sweep names the body in [base], not in the grid: the table has no body column
    sweep = tomllib.loads((ROOT / "sweeps" / "bodies_stretch.toml").read_text(encoding="utf-8"))
    stretch["body"] = sweep["base"]["body"]
    t = pd.concat([pd.read_csv(data / "bodies.csv"), stretch])
    assert set(t["body"]) == set(TITLES), sorted(set(t["body"]))
    return t


def test_the_pages_table_is_the_sweep():
    page = (ROOT / "docs" / "bodies.md").read_text(encoding="utf-8")
    t = _table()
    for body, seeds in (("robotis_op3", range(200, 220)), ("hello_robot_stretch", range(400, 420))):
        assert sorted(set(t[t["body"] == body]["seed"])) == list(seeds), body
    assert (t["status"] == "done").all()
    for row in table_rows(t):
        assert row in page, row


def test_the_page_says_which_bodies_meet_the_criteria():
    """The issue's criteria: at least 18 of 20 seeds within 10% of the body's true reach and a
    median |error| of at most 5%. The page's verdict for each body and tool must be the
    table's; and V_th must fall as the true reach grows, as the page says."""
    page = (ROOT / "docs" / "bodies.md").read_text(encoding="utf-8")
    t = _table()
    medians = []
    groups = sorted(
        t.groupby(["body", "tool_length_m"]), key=lambda g: g[1]["true_reach_m"].iloc[0]
    )
    for (body, tool), g in groups:
        e = g["learned_reach_error"].abs()
        meets = (e <= 0.1).sum() >= 18 and e.median() <= 0.05
        verdict = f"{TITLES[body]}, {100 * tool:.0f} cm tool: {'meets' if meets else 'misses'} the criteria"
        assert verdict in page, verdict
        medians.append(g["v_th_final"].median())
    assert medians == sorted(medians, reverse=True)
    assert "V_th falls as the true reach grows" in page


def test_the_page_says_where_stretchs_learned_reaches_fall():
    """docs/bodies.md's sentence on the values Stretch's learned reach takes (each error, on
    how many seeds, per tool) and what one V_th step moves it by, from
    docs/data/bodies_stretch.csv: catches the sentence drifting from the table."""
    page = " ".join((ROOT / "docs" / "bodies.md").read_text(encoding="utf-8").split())
    t = pd.read_csv(ROOT / "docs" / "data" / "bodies_stretch.csv")
    said = {}
    for tool, g in t.groupby("tool_length_m"):
        counts = g["learned_reach_error"].round(6).value_counts()  # most seeds first
        said[tool] = " and ".join(f"{100 * e:+.1f}% on {n} seeds" for e, n in counts.items())
    sentence = f"(without the tool {said[0.0]}, with it {said[0.12]}, in"
    assert sentence in page, sentence
    bare_errors = sorted(t[t["tool_length_m"] == 0.0]["learned_reach_error"].unique())
    step = 100 * (bare_errors[-1] - bare_errors[0])  # two values: one step of V_th apart
    reach = t[t["tool_length_m"] == 0.0]["true_reach_m"].iloc[0]
    assert (
        f"moves it by {step:.1f}% of the {reach:.3f} m reach, about {step * reach:.1f} cm" in page
    )
