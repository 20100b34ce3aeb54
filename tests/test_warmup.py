"""reproduce's background warm-up (cx_bodysize.warmup): which runs it makes, that its child
runs them and leaves nothing behind, and that it is off with the background builds."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from cx_bodysize import experiment, warmup
from cx_bodysize.accuracy import AccuracyConfig
from cx_bodysize.engine import compiled, select
from cx_bodysize.pb import ParallaxParams
from cx_bodysize.validation import to_dict


def _reproduce_runs():
    return [(e, c) for e in experiment.experiments() for _, c in e.reproduce_runs()]


def test_the_arena_warms_up_with_one_ball_and_no_fig7():
    requests = warmup.warm_up_runs(_reproduce_runs())
    assert [r["experiment"] for r in requests] == ["arena"]
    (arena,) = requests
    assert arena["config"]["balls"] == 1 and arena["config"]["fig7"] is False
    reproduce = dict(experiment.get("arena").reproduce_runs())["arena"]
    # the same kind of run otherwise: the same robot, tool and circuits
    assert arena["config"]["tool_length_m"] == reproduce.tool_length_m
    assert arena["config"]["loop"] == to_dict(reproduce)["loop"]


def test_no_warm_up_when_it_or_the_background_builds_are_off(monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "0")
    assert warmup.start(_reproduce_runs()) is None
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "1")
    monkeypatch.setenv("CX_BODYSIZE_WARMUP", "0")
    assert warmup.start(_reproduce_runs()) is None


class _Cheap:
    """An experiment whose warm-up is a small accuracy run on the runtime."""

    name = "parallax"

    def warm_up_config(self, config):
        return AccuracyConfig(n=3, params=ParallaxParams(n=8, gain_step=0.5))


@pytest.mark.skipif(not select.compiler_available(), reason="no C++ compiler or make")
def test_the_warm_up_child_fills_the_build_cache_and_leaves_no_files(monkeypatch, tmp_path):
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "1")
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(cache))
    monkeypatch.setenv("TMPDIR", str(tmp))  # the child's run folders
    monkeypatch.setattr(warmup.tempfile, "tempdir", str(tmp))  # its request
    proc = warmup.start([(_Cheap(), None)], engine="standalone")
    assert proc is not None
    deadline = time.monotonic() + 600
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert proc.returncode == 0
    builds = compiled.cache_info()["builds"]  # the same cache folder as the child's
    # The 3 estimates run one by one on the single-estimate build (a first run builds
    # no chunk size for them: batching.BUILD_AFTER_ESTIMATES), built ahead.
    assert [b["batch"] for b in builds] == [1]
    assert os.listdir(tmp) == []  # the request is read and removed, the run's folder too
    warmup.stop(proc)  # ending one that has ended is fine


def test_a_stopped_warm_up_is_gone(monkeypatch, tmp_path):
    monkeypatch.setenv("CX_BODYSIZE_PREFETCH", "1")
    monkeypatch.setattr(warmup.tempfile, "tempdir", str(tmp_path))
    proc = warmup.start([(_Cheap(), None)], engine="runtime")
    warmup.stop(proc)
    assert proc.poll() is not None


def test_the_child_runs_each_request_into_a_folder_it_removes(monkeypatch, tmp_path):
    seen = []

    def fake_run(exp, config, seed, out, **kwargs):
        seen.append((exp.name, config, Path(out)))
        assert Path(out).parent.is_dir()
        raise RuntimeError("a failed warm-up run changes nothing")

    monkeypatch.setattr(experiment, "run_and_write", fake_run)
    request = tmp_path / "request.json"
    config = AccuracyConfig(n=3)
    request.write_text(
        json.dumps(
            {"engine": None, "runs": warmup.warm_up_runs([(_Cheap(), None)]) * 2},
        )
    )
    assert warmup.main([str(request)]) == 0
    assert not request.exists()
    assert [s[0] for s in seen] == ["parallax", "parallax"]
    assert seen[0][1] == _Cheap().warm_up_config(config)
    assert not any(s[2].parent.exists() for s in seen)


@pytest.mark.parametrize("name", ["catch", "plan", "gap", "gap_robot", "parallax"])
def test_experiments_without_a_warm_up_name_none(name):
    exp = experiment.get(name)
    assert exp.warm_up_config(exp.default_config()) is None
