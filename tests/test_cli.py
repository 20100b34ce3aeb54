import json
import os
import sys

import pytest

from cx_bodysize.cli import main


def test_parallax_prints_network_and_eq1(capsys, tmp_path):
    png = tmp_path / "sub" / "raster.png"
    assert main(["parallax", "--alpha", "40", "--beta", "52", "--deg", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    lines = dict(line.split(" = ", 1) for line in out.splitlines() if " k = " in line)
    k_net, k_eq1 = float(lines["network k"]), float(lines["Eq. 1   k"])
    assert k_eq1 == pytest.approx(3.0916, abs=1e-3)
    assert abs(k_net - k_eq1) <= 0.1
    assert png.stat().st_size > 1000


def test_parallax_out_of_range_is_reported(capsys):
    assert main(["parallax", "--alpha", "0.3", "--beta", "0.33"]) == 0
    assert "out of range" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, match",
    [
        (["parallax", "--alpha", "40", "--beta", "30", "--deg"], "beta must exceed alpha"),
        (["parallax", "--alpha", "x", "--beta", "1"], "--alpha"),
        (["parallax", "--alpha", "nan", "--beta", "1"], "finite"),
        (["parallax", "--alpha", "0.5"], "--alpha and --beta"),
        (["parallax", "--sweep"], "--out"),
        (["frobnicate"], "invalid choice"),
        (["reproduce", "--seed", "-1"], "seed"),
        (["reproduce", "--workers", "0"], "expected workers >= 1"),
        (["reproduce", "--workers", "two"], "expected a number of workers, got 'two'"),
        (["parallax", "--alpha", "40", "--beta", "52", "--deg", "--plot", "r.txt"], ".png"),
        (["parallax", "--alpha", "40", "--beta", "52", "--deg", "--nwb"], "--nwb"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert match in err


def test_unwritable_out_exits_2(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["parallax", "--sweep", "--out", str(blocker / "deeper")]) == 2
    assert "cannot create" in capsys.readouterr().err
    if os.geteuid() != 0:  # root can write anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        assert main(["parallax", "--sweep", "--out", str(ro)]) == 2


def test_sweep_writes_summary_last_and_consistent(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["parallax", "--sweep", "--cases", "60", "--seed", "3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == "parallax" and summary["seed"] == 3
    rows = (out / "trials.csv").read_text().splitlines()
    assert len(rows) == 61
    assert summary["accuracy"] >= 0.95
    for name in ("accuracy.png", "raster.png"):
        assert (out / name).stat().st_size > 1000
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.slow
def test_reproduce_writes_the_report_of_every_experiment(tmp_path, capsys):
    import shutil
    from pathlib import Path

    out = tmp_path / "r"
    done = Path(__file__).resolve().parents[1] / "results"
    if (done / "report.md").exists():  # CI ran the README's reproduce: resume from it
        shutil.copytree(done, out)
    assert main(["reproduce", "--out", str(out), "--resume"]) == 0
    report = (out / "report.md").read_text()
    for figure in (
        "parallax/accuracy.png",
        "catch_tool/threshold.png",
        "catch_no_tool/threshold.png",
        "gap/attempt_rate.png",
        "arena/trajectory.png",
    ):
        assert figure in report
        assert (out / figure).stat().st_size > 1000, figure
    for kind, folder in (
        ("parallax", "parallax"),
        ("catch", "catch_tool"),
        ("catch", "catch_no_tool"),
        ("gap", "gap"),
        ("arena", "arena"),
    ):
        assert json.loads((out / folder / "summary.json").read_text())["kind"] == kind
    assert "Not yet reproduced" not in report


@pytest.mark.parametrize(
    "argv, match",
    [
        (["catch", "--tool-length", "0.5", "--out", "OUT"], "tool_length_m"),
        (["catch", "--balls", "0", "--out", "OUT"], "CatchConfig.balls"),
        (["catch", "--tool", "--no-tool", "--out", "OUT"], "not allowed with"),
        (["gap", "--flies", "-3", "--out", "OUT"], "GapConfig.flies"),
        (["arena", "--balls", "x", "--out", "OUT"], "--balls"),
    ],
)
def test_experiment_commands_reject_bad_arguments(capsys, tmp_path, argv, match):
    argv = [str(tmp_path / "o") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err
    assert not (tmp_path / "o").exists()  # nothing written for a bad argument


def test_catch_into_a_file_path_exits_2(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["catch", "--balls", "1", "--out", str(blocker / "deeper")]) == 2
    assert "cannot create" in capsys.readouterr().err


# -- flags derived from the configs ---------------------------------------------------------
def test_every_scalar_config_field_has_a_flag_whose_help_gives_the_configs_default():
    """A flag typed by hand drifts from its field (catch's --max-trials said 150 while the
    config's default was 300); derived ones cannot."""
    import dataclasses

    from cx_bodysize import experiment
    from cx_bodysize.cli import build_parser, config_flags

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for exp in experiment.experiments():
        parser = sub.choices[exp.name]
        default = exp.default_config()
        scalar = {f.name for f in dataclasses.fields(exp.config_type)} & {
            names[0][2:].replace("-", "_") for names, _ in config_flags(exp)
        }
        for name in scalar:
            action = next((a for a in parser._actions if a.dest in (f"cfg__{name}", name)), None)
            assert action is not None, f"{exp.name}: no flag for {name}"
            if action.dest == f"cfg__{name}":
                shown = (
                    repr(getattr(default, name))
                    if isinstance(getattr(default, name), str)
                    else getattr(default, name)
                )
                assert f"default {shown})" in action.help, (exp.name, name, action.help)
    catch = sub.choices["catch"]
    max_trials = next(a for a in catch._actions if "--max-trials" in a.option_strings)
    assert f"default {experiment.get('catch').default_config().max_trials})" in max_trials.help


def test_derived_flags_and_their_aliases_set_the_config_before_any_work(capsys):
    from cx_bodysize import experiment
    from cx_bodysize.cli import _config_of, build_parser

    args = build_parser().parse_args(
        ["catch", "--balls", "2", "--tool-length", "0.06", "--max-trials", "7", "--no-tool"]
    )
    config, seed = _config_of(experiment.get("catch"), args)
    # --tool-length overrides --no-tool, and --set overrides both.
    assert (config.balls, config.tool_length_m, config.max_trials, seed) == (2, 0.06, 7, 0)
    args = build_parser().parse_args(["plan", "--no-compare-single", "--set", "balls=3"])
    config, _ = _config_of(experiment.get("plan"), args)
    assert config.compare_single is False and config.balls == 3
    assert main(["catch", "--balls", "0", "--out", "/nonexistent/never"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "balls" in err and "0" in err
    assert main(["gap_robot", "--gaps", "many"]) == 2
    assert "--gaps" in capsys.readouterr().err


def test_a_shipped_config_is_found_by_name_wherever_the_command_runs(tmp_path, monkeypatch, capsys):
    """--config catch_tool failed outside the checkout: the configs were no package data."""
    from cx_bodysize.cli import build_parser, shipped_configs

    monkeypatch.chdir(tmp_path)
    args = build_parser().parse_args(["catch", "--config", "catch_tool"])
    assert args.config.name == "catch_tool.toml" and args.config.is_file()
    assert set(shipped_configs()) >= {"catch_tool", "catch_no_tool", "plan", "gap_robot"}
    assert main(["catch", "--config", "catch_tol", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "catch_tol" in err and "catch_tool" in err
    assert not (tmp_path / "x").exists()


_DYING = """
import os
from dataclasses import dataclass

from cx_bodysize import experiment
from cx_bodysize.experiment import Experiment, Result
from cx_bodysize.validation import Validated, param


@dataclass(frozen=True)
class EndsConfig(Validated):
    how: str = param("exit", choices=("exit", "raise", "ok"))


class Ends(Experiment):
    name = "ends_test_experiment"
    config_type = EndsConfig
    title = "a run that ends its worker, raises, or writes a row"

    def run(self, config, seed, ctx):
        if config.how == "exit":
            os._exit(3)
        if config.how == "raise":
            raise ValueError("ends_test_experiment: asked to fail")
        ctx.table("rows", ("seed",)).append({"seed": seed})
        return Result({"done": True})

    def headline(self, result):
        return "ends: done"


EXPERIMENT = experiment.register(Ends(), replace=True)
"""


@pytest.fixture
def ends(tmp_path, monkeypatch):
    """An experiment in a module of its own, which reproduce's workers import."""
    from cx_bodysize import experiment

    (tmp_path / "cx_ends_test.py").write_text(_DYING)
    monkeypatch.syspath_prepend(str(tmp_path))  # the spawned workers get this sys.path
    import cx_ends_test

    yield cx_ends_test
    experiment._REGISTRY.pop("ends_test_experiment", None)
    sys.modules.pop("cx_ends_test", None)


def _workers_args(**kw):
    import argparse

    return argparse.Namespace(**{"seed": 0, "engine": None, "resume": False, **kw})


@pytest.mark.parametrize("how, error", [("exit", RuntimeError), ("raise", ValueError)])
def test_a_run_that_fails_in_a_worker_ends_reproduce_with_its_error(ends, tmp_path, how, error):
    """A run whose worker process dies, or that raises, is an error of the whole
    ``reproduce``, named; it does not hang, and the other runs are ended."""
    from cx_bodysize.cli import _run_in_workers

    exp, cfg = ends.EXPERIMENT, ends.EndsConfig
    runs = [(exp, "bad", cfg(how=how)), *((exp, f"ok{i}", cfg(how="ok")) for i in range(3))]
    with pytest.raises(error, match="'bad'" if how == "exit" else "asked to fail"):
        _run_in_workers(_workers_args(), runs, tmp_path / "out", 2)
    assert not (tmp_path / "out" / "bad" / "summary.json").exists()


def test_runs_in_workers_write_what_a_run_here_writes(ends, tmp_path, capsys):
    """The workers' folders are those of ``run_and_write`` in this process (the rows and the
    summary but its time), and each run's line is printed."""
    from cx_bodysize import experiment
    from cx_bodysize.cli import _run_in_workers

    exp, cfg = ends.EXPERIMENT, ends.EndsConfig
    runs = [(exp, f"ok{i}", cfg(how="ok")) for i in range(3)]
    made = _run_in_workers(_workers_args(seed=5), runs, tmp_path / "w", 2)
    assert made == {"ok0", "ok1", "ok2"}
    assert capsys.readouterr().out.count("ends: done") == 3
    here = experiment.run_and_write(exp, cfg(how="ok"), 5, tmp_path / "here")
    for i in range(3):
        folder = tmp_path / "w" / f"ok{i}"
        assert (folder / "rows.csv").read_bytes() == (tmp_path / "here" / "rows.csv").read_bytes()
        kept = experiment.run_and_write(exp, cfg(how="ok"), 5, folder, resume=True)
        assert kept.resumed and kept.summary["done"] is True and here.summary["done"] is True


def test_experiments_in_workers_write_the_files_of_runs_here(tmp_path, capsys):
    """Two real experiments (a short catch run and the parallax sweep) in two workers write
    the tables of the same runs in this process byte for byte: each run draws from its own
    seed only, whatever process runs it and whatever ran there before."""
    from cx_bodysize import experiment
    from cx_bodysize.accuracy import AccuracyConfig
    from cx_bodysize.cli import _run_in_workers
    from robot_bridge.experiments.catch import CatchConfig

    catch, parallax = experiment.get("catch"), experiment.get("parallax")
    runs = [
        (catch, "catch", CatchConfig(balls=1, max_trials=4)),
        (parallax, "parallax", AccuracyConfig(n=24)),
    ]
    _run_in_workers(_workers_args(seed=3), runs, tmp_path / "w", 2)
    for exp, folder, config in runs:
        experiment.run_and_write(exp, config, 3, tmp_path / "here" / folder, figures=False)
        tables = sorted(p.name for p in (tmp_path / "here" / folder).glob("*.csv"))
        assert tables, folder
        for name in tables:
            ours = (tmp_path / "w" / folder / name).read_bytes()
            assert ours == (tmp_path / "here" / folder / name).read_bytes(), (folder, name)
