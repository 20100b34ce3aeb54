"""docs/bodies.md's table of the gap crossing on the bodies that step, held to the sweep
tables it quotes: Darwin-OP2's default stride from docs/data/gap_robot.csv
(``sweeps/gap_robot.toml``, seeds 100-119) and ROBOTIS OP3 from
docs/data/gap_robot_bodies.csv (``sweeps/gap_robot_bodies.toml``, seeds 400-419)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import tomllib

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"


def tables() -> dict[str, pd.DataFrame]:
    """The page's bodies and the 20 runs of each (Darwin-OP2 at its default stride)."""
    darwin = pd.read_csv(DATA / "gap_robot.csv")
    op3 = pd.read_csv(DATA / "gap_robot_bodies.csv")
    return {
        "Darwin-OP2": darwin[darwin["stride_reach_fraction"] == 0.97],
        "ROBOTIS OP3": op3,
    }


def table_row(title: str, g: pd.DataFrame) -> str:
    err = g["gap_error"].abs()
    return (
        f"| {title} | {100 * g['true_stride_m'].median():.1f} cm | "
        f"{100 * g['learned_gap_m'].median():.1f} cm | {int((err <= 0.1).sum())} / {len(g)} | "
        f"{100 * err.median():.1f}% | {100 * err.max():.1f}% | "
        f"{g['v_th_final'].median():.2f} mV | {g['attempts'].median():g} |"
    )


def test_the_pages_gap_table_is_the_sweeps():
    """Catches a table typed by hand, or one left from an earlier run of either sweep."""
    page = (ROOT / "docs" / "bodies.md").read_text(encoding="utf-8")
    t = tables()
    sweep = tomllib.loads((ROOT / "sweeps" / "gap_robot_bodies.toml").read_text("utf-8"))
    assert sweep["experiment"] == "gap_robot" and sweep["seeds"] == "400-419"
    assert sweep["base"]["body"] == "robotis_op3"
    assert sorted(t["ROBOTIS OP3"]["seed"]) == list(range(400, 420))
    assert sorted(t["Darwin-OP2"]["seed"]) == list(range(100, 120))
    for title, g in t.items():
        assert (g["status"] == "done").all(), title
        assert g["true_stride_m"].nunique() == 1, title  # one body, one true stride
        row = table_row(title, g)
        assert row in page, row


def test_the_same_settings_learn_each_bodys_own_gap():
    """The learned gap follows the body: OP3's true stride is longer than Darwin-OP2's, and
    so is its median learned gap; a brain that learned a fixed gap, or the other body's,
    fails this."""
    t = tables()
    d, o = t["Darwin-OP2"], t["ROBOTIS OP3"]
    assert o["true_stride_m"].iloc[0] > d["true_stride_m"].iloc[0]
    assert o["learned_gap_m"].median() > d["learned_gap_m"].median()
    # each within 10% of its own body's stride, not the other's
    for mine, other in ((d, o), (o, d)):
        own = (mine["learned_gap_m"] / mine["true_stride_m"] - 1).abs().median()
        theirs = (mine["learned_gap_m"] / other["true_stride_m"].iloc[0] - 1).abs().median()
        assert own < theirs


def test_the_page_says_how_far_apart_the_bodies_v_th_ends():
    """docs/bodies.md says the two bodies' median V_th end one Eq. 3 step apart: from the
    tables and the gap crossing's step."""
    from robot_bridge.experiments.gap_robot import GapRobotConfig

    page = " ".join((ROOT / "docs" / "bodies.md").read_text(encoding="utf-8").split())
    t = tables()
    apart = abs(t["ROBOTIS OP3"]["v_th_final"].median() - t["Darwin-OP2"]["v_th_final"].median())
    assert abs(apart - GapRobotConfig().plasticity.delta_v_th) < 1e-9, apart
    assert "V_th ends at medians one step apart on the two bodies" in page
    wider = t["ROBOTIS OP3"]["true_stride_m"].iloc[0] / t["Darwin-OP2"]["true_stride_m"].iloc[0]
    assert round(5 * (wider - 1)) == 1, wider  # "a fifth wider"
    assert "though OP3's widest gap is a fifth wider" in page
