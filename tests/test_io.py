import json

import numpy as np
import pytest

from cx_bodysize.io import atomic_write_text, read_json, write_csv, write_json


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
