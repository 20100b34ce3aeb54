"""Result files: atomic writes of regular files only, schema-tagged JSON, tidy CSV, and
figures written without float noise."""

import csv
import json
import os
import re
import stat
from dataclasses import dataclass

import numpy as np
import pytest

from cx_bodysize import experiment
from cx_bodysize.experiment import Experiment, Result, run_and_write
from cx_bodysize.io import (
    EXACT_KINDS,
    FLOAT_DIGITS,
    RowLog,
    atomic_write_bytes,
    atomic_write_text,
    check_writable_file,
    read_json,
    write_csv,
    write_json,
)
from cx_bodysize.validation import Validated, param


def test_json_round_trip_with_numpy_and_nan(tmp_path):
    p = write_json(
        tmp_path / "a.json", {"x": np.float64(1.5), "v": np.arange(3), "n": np.nan}, kind="thing"
    )
    data = read_json(p, kind="thing")
    assert data["x"] == 1.5 and data["v"] == [0, 1, 2] and data["n"] is None
    assert data["schema"] == 1


def test_read_json_rejects_corrupt_and_foreign_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_json(bad, kind="thing")
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"hello": 1}))
    with pytest.raises(ValueError, match="not a cx_bodysize file"):
        read_json(foreign, kind="thing")
    other = write_json(tmp_path / "other.json", {}, kind="other")
    with pytest.raises(ValueError, match="holds a 'other'"):
        read_json(other, kind="thing")
    with pytest.raises(ValueError, match="cannot read"):
        read_json(tmp_path / "missing.json", kind="thing")


def test_failed_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "s.json"
    atomic_write_text(p, "old")

    class Boom:
        pass

    with pytest.raises(TypeError):
        write_json(p, {"x": Boom()}, kind="thing")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["s.json"]


def test_csv_is_tidy(tmp_path):
    p = write_csv(tmp_path / "t.csv", [{"a": 1, "b": np.nan}, {"a": 2, "b": 0.5}], ["a", "b"])
    assert p.read_text().splitlines() == ["a,b", "1,", "2,0.5"]


# -- atomic writes replace only a regular file ---------------------------------------------
def _targets(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.json"
    folder.mkdir()
    return {"FIFO": fifo, "folder": folder}


def test_an_atomic_write_refuses_a_fifo_or_a_folder_and_names_the_path(tmp_path):
    for what, target in _targets(tmp_path).items():
        for write in (
            lambda p: atomic_write_text(p, "x"),
            lambda p: atomic_write_bytes(p, b"x"),
            lambda p: write_json(p, {"x": 1}, kind="thing"),
            lambda p: write_csv(p, [{"a": 1}], ["a"]),
        ):
            with pytest.raises(ValueError, match=rf"{re.escape(repr(str(target)))}.*{what}"):
                write(target)
        assert target.is_dir() if what == "folder" else stat.S_ISFIFO(target.stat().st_mode)
    # No temporary file is left behind.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.json", "pipe.json"]


def test_an_atomic_write_refuses_a_socket(tmp_path):
    import socket

    path = tmp_path / "s.sock"
    if len(str(path)) > 100:  # AF_UNIX paths are limited to about 108 bytes
        pytest.skip("tmp_path too long for a socket")
    with socket.socket(socket.AF_UNIX) as sock:
        sock.bind(str(path))
        with pytest.raises(ValueError, match="a socket"):
            atomic_write_text(path, "x")
    assert stat.S_ISSOCK(path.lstat().st_mode)


def test_a_row_log_and_the_writable_check_refuse_a_fifo_without_blocking(tmp_path):
    fifo = _targets(tmp_path)["FIFO"]
    # A reader is open, so that an open for writing would not block on the old code.
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        with pytest.raises(ValueError, match="pipe.json.*FIFO"):
            RowLog(fifo, ["a"])
        with pytest.raises(ValueError, match="pipe.json.*FIFO"):
            check_writable_file(fifo, what="--plot")
    finally:
        os.close(reader)


def test_an_atomic_write_goes_through_a_symlink_to_its_target(tmp_path):
    real = tmp_path / "real.json"
    atomic_write_text(real, "old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new"
    # A dangling link creates its target, as open(path, "w") would.
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "made.json")
    write_json(dangling, {"x": 1}, kind="thing")
    assert dangling.is_symlink() and read_json(tmp_path / "made.json", kind="thing")["x"] == 1
    # A link to what is not a regular file is refused, naming the link and its target.
    fifo = _targets(tmp_path)["FIFO"]
    to_fifo = tmp_path / "to_fifo.json"
    to_fifo.symlink_to(fifo)
    with pytest.raises(ValueError, match=r"to_fifo\.json.*FIFO.*symlink to .*pipe\.json"):
        atomic_write_text(to_fifo, "x")


def test_an_oserror_of_a_write_names_the_users_path_not_the_temporary_file(tmp_path):
    target = tmp_path / "no_such_folder" / "summary.json"
    with pytest.raises(FileNotFoundError) as err:
        atomic_write_text(target, "x")
    assert err.value.filename == str(target)
    assert ".tmp" not in str(err.value) and str(target) in str(err.value)


# -- floats without noise ---------------------------------------------------------------
def test_json_figures_are_written_without_float_noise_and_read_back_within_the_rounding(
    tmp_path,
):
    rng = np.random.default_rng(0)
    values = (rng.standard_normal(200) * 10.0 ** rng.integers(-8, 8, 200)).tolist()
    trace = [0.1 * k for k in range(1, 8)]  # 0.30000000000000004, 0.7000000000000001, ...
    p = write_json(tmp_path / "s.json", {"trace": trace, "values": values}, kind="thing")
    text = p.read_text()
    assert "0.30000000000000004" not in text and "0.7000000000000001" not in text
    back = read_json(p, kind="thing")
    assert back["trace"] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    assert back["values"] == pytest.approx(values, rel=0.5 * 10.0 ** (1 - FLOAT_DIGITS), abs=0)
    # Written again from what was read, the file is the same bytes (rounding is stable).
    again = write_json(tmp_path / "t.json", back, kind="thing")
    assert again.read_bytes() == p.read_bytes()


def test_model_files_keep_every_digit():
    from cx_bodysize import model

    assert {model._KIND, model._MULTI_KIND} == EXACT_KINDS


def test_a_saved_model_keeps_its_exact_threshold(tmp_path):
    from cx_bodysize import BodySizeModel

    m = BodySizeModel(seed=0)
    m.v_th = 0.1 + 0.2
    back = BodySizeModel.load(m.save(tmp_path / "model.json"))
    assert back.v_th == 0.30000000000000004


def test_csv_tables_are_written_without_float_noise(tmp_path):
    rows = [{"t": 0.1 * k, "x": 1 / 3, "n": k, "ok": k % 2 == 0} for k in range(4)]
    p = write_csv(tmp_path / "t.csv", rows, ["t", "x", "n", "ok"])
    log = RowLog(tmp_path / "log.csv", ["t", "x", "n", "ok"])
    log.extend(rows[:2])
    for row in rows[2:]:
        log.append(row)
    log.close()
    assert p.read_bytes() == (tmp_path / "log.csv").read_bytes()
    assert p.read_text().splitlines() == [
        "t,x,n,ok",
        "0.0,0.333333333333,0,True",
        "0.1,0.333333333333,1,False",
        "0.2,0.333333333333,2,True",
        "0.3,0.333333333333,3,False",
    ]
    with open(p, newline="") as fh:
        back = list(csv.DictReader(fh))
    for r, b in zip(rows, back, strict=True):
        assert float(b["x"]) == pytest.approx(r["x"], rel=5e-12, abs=0)
    assert log.rows == rows  # what the run holds in memory keeps every digit


@dataclass(frozen=True)
class _Noisy(Validated):
    """A config for a run whose figures carry float noise.

    Attributes
    ----------
    n : int
        Rows to write.
    """

    n: int = param(3, ge=1)


class _NoisyExperiment(Experiment):
    """Rows and a summary of sums of 0.1 (0.30000000000000004 and the like)."""

    name = "noisy_io_test"
    config_type = _Noisy
    title = "float noise"

    def run(self, config, seed, ctx):
        table = ctx.table("trials", ("i", "x"))
        for i in range(config.n):
            table.append({"i": i, "x": 0.1 * (i + 1)})
        return Result({"trace": [0.1 * (i + 1) for i in range(config.n)]})


@pytest.fixture
def noisy():
    yield experiment.register(_NoisyExperiment(), replace=True)
    experiment._REGISTRY.pop(_NoisyExperiment.name, None)


def test_resume_keeps_a_run_written_rounded_and_reruns_one_rewritten_since(noisy, tmp_path):
    out = tmp_path / "run"
    first = run_and_write(noisy, _Noisy(n=3), 1, out, figures=False)
    assert first["trace"][2] == 0.30000000000000004  # the in-memory result keeps its digits
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trace"] == [0.1, 0.2, 0.3]
    assert (out / "trials.csv").read_text().splitlines()[3] == "2,0.3"
    said = []
    kept = run_and_write(noisy, _Noisy(n=3), 1, out, resume=True, say=said.append)
    assert kept.resumed and kept["trace"] == [0.1, 0.2, 0.3], said
    # A summary.json rewritten since (here with every digit) no longer matches the sha256
    # it recorded of itself: the run is made again, saying so, and is the same run.
    summary["trace"] = first["trace"]
    (out / "summary.json").write_text(json.dumps(summary))
    said.clear()
    again = run_and_write(noisy, _Noisy(n=3), 1, out, resume=True, say=said.append)
    assert not again.resumed and any("summary.json" in line for line in said), said
    assert json.loads((out / "summary.json").read_text())["trace"] == [0.1, 0.2, 0.3]


# -- the old column names ------------------------------------------------------------------
def test_read_table_renames_an_old_vocabulary_table_and_warns(tmp_path):
    import warnings

    import pandas as pd

    from cx_bodysize.io import OLD_COLUMN_NAMES, read_table

    old = tmp_path / "attempts.csv"
    old.write_text("fly,v_th_mV,k_est,attempt,explored\n0,-59.5,2.5,True,False\n")
    with pytest.warns(FutureWarning) as said:
        t = read_table(old)
    assert list(t.columns) == ["fly", "v_th", "k", "attempted", "explore"]
    assert t["v_th"].tolist() == [-59.5] and t["k"].tolist() == [2.5]
    messages = [str(w.message) for w in said if issubclass(w.category, FutureWarning)]
    assert len(messages) == len(OLD_COLUMN_NAMES)
    for o, n in OLD_COLUMN_NAMES.items():
        assert any(f"'{o}'" in m and f"'{n}'" in m for m in messages), (o, n)
    # A DataFrame reads the same, and is not changed in place.
    frame = pd.read_csv(old)
    with pytest.warns(FutureWarning):
        assert list(read_table(frame).columns) == list(t.columns)
    assert "k_est" in frame.columns

    new = tmp_path / "new.csv"
    new.write_text("fly,v_th,k,attempted,explore\n0,-59.5,2.5,True,False\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = read_table(new)
    assert back.equals(t)


def test_the_tables_written_use_no_old_column_name():
    from cx_bodysize.accuracy import TRIAL_COLUMNS
    from cx_bodysize.fly.experiment import ATTEMPT_COLUMNS, DEVELOPMENT_COLUMNS
    from cx_bodysize.io import OLD_COLUMN_NAMES

    for columns in (TRIAL_COLUMNS, ATTEMPT_COLUMNS, DEVELOPMENT_COLUMNS):
        assert not set(columns) & set(OLD_COLUMN_NAMES), columns
