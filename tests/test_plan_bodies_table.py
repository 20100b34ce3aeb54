"""docs/bodies.md's table of the n-step plan on ROBOTIS OP3 and Hello Robot Stretch, held to
the sweep table it quotes (docs/data/plan_bodies.csv, written by ``cx-bodysize sweep --file
sweeps/plan_bodies.toml``)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TITLES = {"robotis_op3": "ROBOTIS OP3", "hello_robot_stretch": "Hello Robot Stretch"}


def table_rows(t: pd.DataFrame) -> list[str]:
    """The page's rows: one per body, in the order of TITLES."""
    rows = []
    for body, title in TITLES.items():
        g = t[t["body"] == body]
        medians = " | ".join(
            f"{100 * g[f'boundary_error.steps{n}'].abs().median():.1f}%" for n in range(4)
        )
        rows.append(
            f"| {title} | {100 * g['step_length_m'].median():.2f} cm | {medians} | "
            f"{int((g['max_abs_boundary_error'] <= 0.1).sum())} / {len(g)} | "
            f"{int(g['boundaries_ordered'].sum())} / {len(g)} |"
        )
    return rows


def test_the_pages_plan_table_is_the_sweep():
    page = (ROOT / "docs" / "bodies.md").read_text(encoding="utf-8")
    t = pd.read_csv(ROOT / "docs" / "data" / "plan_bodies.csv")
    assert set(t["body"]) == set(TITLES)
    for body in TITLES:
        assert sorted(t[t["body"] == body]["seed"]) == list(range(400, 420)), body
    assert (t["status"] == "done").all()
    for row in table_rows(t):
        assert row in page, row


def test_the_page_says_which_seeds_miss_and_why():
    """The page's account of the seeds whose worst neuron is beyond 10%, per body, is the
    table's: how many, how far, and which neuron; a boundary beyond the test grid (an
    infinite error) must be said to be the protocol's, not the learning's."""
    page = " ".join((ROOT / "docs" / "bodies.md").read_text(encoding="utf-8").split())
    t = pd.read_csv(ROOT / "docs" / "data" / "plan_bodies.csv")
    stretch = t[t["body"] == "hello_robot_stretch"]
    assert (stretch["max_abs_boundary_error"] <= 0.1).all()
    assert "On Stretch all four neurons are within 10% on every seed" in page
    op3 = t[t["body"] == "robotis_op3"]
    miss = op3[op3["max_abs_boundary_error"] > 0.1]
    worst = miss["max_abs_boundary_error"].max()
    said = (
        f"On OP3 the worst neuron is beyond 10% in {len(miss)} seeds (at most {100 * worst:.1f}%)"
    )
    assert said in page, said
    assert (miss["boundary_error.steps0"].abs() > 0.1).all()
    assert "in each of them it is the n = 0 neuron" in page
    assert not (t[[f"boundary_error.steps{n}" for n in range(4)]].abs() == float("inf")).any().any()
