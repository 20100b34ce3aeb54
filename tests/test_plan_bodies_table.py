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
    page = (ROOT / "docs" / "bodies.md").read_text(encoding="utf-8")
    t = pd.read_csv(ROOT / "docs" / "data" / "plan_bodies.csv")
    stretch = t[t["body"] == "hello_robot_stretch"]
    misses = stretch[stretch["max_abs_boundary_error"] > 0.1]
    assert len(misses) == 2 and (misses["boundary_error.steps3"] == float("inf")).all()
    assert "the two seeds that miss" in page
    op3 = t[t["body"] == "robotis_op3"]["max_abs_boundary_error"]
    assert (op3 > 0.1).sum() == 7 and f"{100 * op3.max():.1f}%" == "11.8%"
    assert "beyond 10% in 7 seeds (at most 11.8%)" in page
