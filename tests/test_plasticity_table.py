"""Eq. 3's parameters are a robot config's ``plasticity`` table (``[config.plasticity]``),
as its loop's sizes are ``loop``; the flat keys of before are read for a release.

What must hold: an old file, ``--set``, flag, sweep key or constructor keyword gives the
same config as the new layout, with a ``FutureWarning`` naming both keys; the two given at
once are refused; a partial table keeps the config's own defaults; a sweep's task keys (and
so its finished tasks) do not move; a finished run of the old layout is resumed.
"""

from __future__ import annotations

import csv
import hashlib
import json
import warnings
from pathlib import Path

import pytest

from cx_bodysize import experiment
from cx_bodysize.cli import main
from cx_bodysize.plasticity import PlasticityParams
from cx_bodysize.validation import ParamError, replace
from robot_bridge.experiments.plan import PlanConfig
from robot_bridge.tasks.catch import CatchConfig
from robot_bridge.tasks.gap import GapRobotConfig
from robot_bridge.tasks.opening import OpeningConfig

ROOT = Path(__file__).resolve().parents[1]


def _write(path: Path, body: str) -> Path:
    path.write_text(body, encoding="utf-8")
    return path


def test_each_robot_configs_own_eq3_defaults_are_its_plasticity_tables():
    # The values the flat fields had (docs/model.md; configs/*.toml).
    assert CatchConfig().plasticity == PlasticityParams(delta_v_th=0.05, explore_prob=0.5)
    assert PlanConfig().plasticity == PlasticityParams(delta_v_th=0.1, explore_prob=0.25)
    assert GapRobotConfig().plasticity == PlasticityParams(
        delta_v_th=0.05, v_th_init=1.0, explore_prob=0.3
    )
    assert OpeningConfig().plasticity == PlasticityParams(
        delta_v_th=0.1, v_th_init=0.9, explore_prob=0.3
    )


def test_an_old_flat_file_reads_as_the_table_with_a_warning_naming_both_keys(tmp_path):
    old = _write(tmp_path / "old.toml", 'experiment = "catch"\n[config]\ndelta_v_th = 0.2\n')
    new = _write(
        tmp_path / "new.toml",
        'experiment = "catch"\n[config.plasticity]\ndelta_v_th = 0.2\n',
    )
    with pytest.warns(
        FutureWarning, match=r"'config\.delta_v_th' is deprecated: write 'config\.plasticity\.delta"
    ):
        _, _, from_old = experiment.load_config(old)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        _, _, from_new = experiment.load_config(new)
    assert from_old == from_new
    # The partial table keeps the catch's own exploration (0.5), not PlasticityParams' 0.1.
    assert from_new.plasticity == PlasticityParams(delta_v_th=0.2, explore_prob=0.5)


def test_a_partial_nested_table_keeps_the_fields_own_defaults(tmp_path):
    """The fly's development table: its plasticity's default explores always (1.0)."""
    path = _write(
        tmp_path / "gap.toml",
        'experiment = "gap"\n[config.development.plasticity]\ndelta_v_th = 0.3\n',
    )
    _, _, config = experiment.load_config(path)
    default = experiment.get("gap").default_config().development.plasticity
    assert config.development.plasticity.delta_v_th == 0.3
    assert config.development.plasticity.explore_prob == default.explore_prob == 1.0


def test_both_keys_at_once_are_refused_naming_both(tmp_path):
    both = _write(
        tmp_path / "both.toml",
        'experiment = "opening"\n[config]\nv_th_init = 0.5\n[config.plasticity]\nv_th_init = 0.7\n',
    )
    with pytest.raises(ValueError, match=r"v_th_init=0\.5 and config\.plasticity\.v_th_init=0\.7"):
        experiment.load_config(both)
    with pytest.raises(ParamError, match="gets both delta_v_th=0.2 and plasticity="):
        CatchConfig(delta_v_th=0.2, plasticity=PlasticityParams())


def test_constructor_replace_and_flags_take_the_old_names():
    want = replace(CatchConfig(), {"plasticity.delta_v_th": 0.2})
    with pytest.warns(FutureWarning, match="CatchConfig's key 'delta_v_th' is deprecated"):
        assert CatchConfig(delta_v_th=0.2) == want
    with pytest.warns(FutureWarning):
        assert replace(CatchConfig(), {"delta_v_th": 0.2}) == want
    with pytest.warns(FutureWarning, match=r"read CatchConfig\.plasticity\.delta_v_th"):
        assert want.delta_v_th == 0.2
    with pytest.raises(ValueError, match=r"CatchConfig\.explore_prob \(now plasticity"):
        with pytest.warns(FutureWarning):
            CatchConfig(explore_prob=2.0)
    # The catch never had a flat v_th_init: not an old key there.
    with pytest.raises(TypeError):
        CatchConfig(v_th_init=1.0)


def test_the_old_flags_set_the_table(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "--engine",
            "numpy",
            "catch",
            "--balls",
            "1",
            "--max-trials",
            "2",
            "--test-step-m",
            "0.05",
            "--delta-v-th",
            "0.3",
            "--explore-prob",
            "0",
            "--no-figures",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    _, _, config = experiment.load_config(out / "config.toml")
    assert config.plasticity == PlasticityParams(delta_v_th=0.3, explore_prob=0.0)
    assert "[config.plasticity]" in (out / "config.toml").read_text()


@pytest.mark.parametrize("sweep", sorted(p.stem for p in (ROOT / "sweeps").glob("*.toml")))
def test_a_committed_sweep_tables_task_keys_are_the_ones_its_file_gives_today(sweep):
    """The digest in a task's key is of the config in the flat layout of before
    (``HasPlasticity.digest_form``): the move into ``plasticity`` keeps every key, so a
    sweep of before resumes its finished tasks."""
    from cx_bodysize.sweep import load_spec, tasks_of

    table = ROOT / "docs" / "data" / f"{sweep}.csv"
    if not table.exists():
        pytest.fail(f"sweeps/{sweep}.toml has no committed table docs/data/{sweep}.csv")
    with open(table, newline="", encoding="utf-8") as fh:
        have = {row["key"] for row in csv.DictReader(fh)}
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)  # no old key in a shipped sweep
        keys = {t["key"] for t in tasks_of(load_spec(ROOT / "sweeps" / f"{sweep}.toml"))}
    assert keys == have, sorted(keys ^ have)[:4]


def test_the_digest_form_is_the_flat_layout_and_keeps_a_set_v_th_init():
    flat = CatchConfig().digest_form()
    assert "plasticity" not in flat and (flat["delta_v_th"], flat["explore_prob"]) == (0.05, 0.5)
    moved = replace(CatchConfig(), {"plasticity.v_th_init": 0.5}).digest_form()
    assert moved["plasticity"] == {"v_th_init": 0.5}  # a new value is a new config
    gap = GapRobotConfig().digest_form()
    assert (gap["delta_v_th"], gap["v_th_init"], gap["explore_prob"]) == (0.05, 1.0, 0.3)


def test_a_finished_run_of_the_old_layout_is_resumed(tmp_path):
    """A run written before the move (its config.toml flat) is the same run: kept."""
    from cx_bodysize.experiment import _summary_sha256, run_and_write
    from cx_bodysize.io import read_toml, write_toml

    config = CatchConfig(balls=1, max_trials=4, test_step_m=0.05)
    out = tmp_path / "catch"
    first = run_and_write("catch", config, 0, out, engine="numpy", figures=False)
    doc = read_toml(out / "config.toml")
    doc["config"].update(doc["config"].pop("plasticity"))  # the flat layout of before
    del doc["config"]["v_th_init"]  # which the catch's had not
    write_toml(out / "config.toml", doc)
    old = (out / "config.toml").read_text()
    assert "plasticity" not in old and "\ndelta_v_th = 0.05\n" in old, old
    summary = json.loads((out / "summary.json").read_text())
    summary["sha256"]["config.toml"] = hashlib.sha256(
        (out / "config.toml").read_bytes()
    ).hexdigest()
    summary["sha256"]["summary.json"] = _summary_sha256(summary)
    (out / "summary.json").write_text(json.dumps(summary))
    said: list[str] = []
    again = run_and_write(
        "catch", config, 0, out, engine="numpy", figures=False, resume=True, say=said.append
    )
    assert again.resumed, said
    assert again["v_th_final"] == first["v_th_final"]
