"""The learned reach's 20-seed tables (docs/data/reach.csv, reach_fresh.csv) against the
criterion of docs/reproduction.md, and Eq. 3's step tuning table (eq3_step_tuning.csv)
against the seeds it may use: catches a committed table that misses the criterion, one
made from other seeds than its sweep file names, and a choice made on reported seeds."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import tomllib

from cx_bodysize.sweep import parse_seeds

ROOT = Path(__file__).resolve().parents[1]
TUNING = set(range(10))


def _sweep(name: str) -> dict:
    return tomllib.loads((ROOT / "sweeps" / f"{name}.toml").read_text(encoding="utf-8"))


def _table(name: str) -> pd.DataFrame:
    return pd.read_csv(ROOT / "docs" / "data" / f"{name}.csv")


@pytest.mark.parametrize("name", ["reach", "reach_fresh"])
def test_the_reach_tables_meet_the_criterion_on_untuned_seeds(name):
    """At the default camera, with and without the tool: at least 90% of 20 seeds within
    10% of the true reach and a median |error| of at most 5% (issue 30's criterion)."""
    sweep, t = _sweep(name), _table(name)
    seeds = set(parse_seeds(sweep["seeds"]))
    assert set(t["seed"]) == seeds and not seeds & TUNING, sorted(seeds)
    assert (t["status"] == "done").all()
    assert sorted(set(t["tool_length_m"])) == sorted(sweep["grid"]["tool_length_m"])
    for tool, g in t.groupby("tool_length_m"):
        e = g["learned_reach_error"].abs()
        assert len(g) == 20, (name, tool)
        assert (e <= 0.10).mean() >= 0.9, (name, tool, sorted(e))
        assert e.median() <= 0.05, (name, tool, e.median())


def test_the_fresh_seeds_are_new():
    """The clean check's seeds are none of another sweep's: a seed any sweep file ran
    before is not fresh."""
    fresh = set(parse_seeds(_sweep("reach_fresh")["seeds"]))
    for path in sorted((ROOT / "sweeps").glob("*.toml")):
        if path.stem == "reach_fresh":
            continue
        seeds = tomllib.loads(path.read_text(encoding="utf-8")).get("seeds")
        if seeds is not None:
            assert not fresh & set(parse_seeds(seeds)), path.name


def test_eq3s_step_was_chosen_on_the_tuning_seeds_alone():
    """The choice's table (eq3_step_choice.csv, made on the body of then) holds the tuning
    seeds only, both steps, and the default step is the one with the smaller median |error|
    without the tool there; today's rerun of that sweep (eq3_step_tuning.csv) holds the
    tuning seeds only too, and the same two steps."""
    from robot_bridge.tasks.catch import CatchConfig

    t = _table("eq3_step_choice")
    assert set(t["seed"]) <= TUNING and (t["status"] == "done").all()
    bare = t[t["tool_length_m"] == 0.0]
    median = bare.groupby("delta_v_th")["learned_reach_error"].apply(lambda e: e.abs().median())
    assert CatchConfig().plasticity.delta_v_th == median.idxmin(), median.to_dict()
    now = _table("eq3_step_tuning")
    assert set(now["seed"]) <= TUNING and (now["status"] == "done").all()
    assert set(now["plasticity.delta_v_th"]) == set(t["delta_v_th"])
    assert set(map(int, now["seed"])) == set(map(int, t["seed"]))


def test_model_md_names_the_adoption_tables_unadopted_seed():
    """docs/model.md says a tool given mid-run is adopted within 60 attempts on all but one
    seed of adoption.csv, and that seed's V_th fell least: both from the table."""
    page = " ".join((ROOT / "docs" / "model.md").read_text(encoding="utf-8").split())
    t = _table("adoption")
    a = t["switch.attempts_to_adopt"]
    late = t[a.isna() | (a > 60)]
    assert len(late) == 1, late["seed"].tolist()
    seed = int(late["seed"].iloc[0])
    assert t["v_th_final"].idxmax() == late.index[0] and t["v_th_final"].nunique() > 1
    assert "adopted within 60 attempts on all but one seed of the adoption table" in page
    assert f"seed {seed}'s V_th had not fallen as far as the others'" in page
