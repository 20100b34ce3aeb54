"""Faults planted in a temporary cache or folder: no silent wrong result, one clear line.

Each case of docs/reliability.md is a test here (or names the test that holds it). The
compiled-engine cases build a small PB network (N = 8) into a private cache folder.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from cx_bodysize import engine
from cx_bodysize.cli import main
from cx_bodysize.engine import compiled, select
from cx_bodysize.pb import ParallaxNetwork, ParallaxParams

needs_compiler = pytest.mark.skipif(
    not select.compiler_available(), reason="no C++ compiler or make"
)
SMALL = ParallaxParams(n=8, gain_step=0.5)
ALPHAS, BETAS = [0.5, 0.7, 0.9], [0.7, 0.9, 1.2]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private, empty build cache; nothing of other tests is loaded."""
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled.CompiledRunner, "_loaded", {})
    return compiled.cache_dir()


@pytest.fixture
def reference():
    return ParallaxNetwork(SMALL, engine="numpy").run_batch(ALPHAS, BETAS).winner


def _build(cache_root):
    net = ParallaxNetwork(SMALL, engine="standalone")
    winners = net.run_batch(ALPHAS, BETAS).winner
    (build,) = compiled._builds(cache_root)
    # The damage below is done to a build on disk that no process has loaded (a loaded
    # server holds its binary open, and Linux refuses to write a running binary).
    compiled.CompiledRunner.close_all()
    return net, winners, build


# -- 1 and 5: a damaged build heals, or fails loudly ---------------------------------------
DAMAGE = {
    "a deleted static array": lambda b: next((b / "static_arrays").iterdir()).unlink(),
    "a truncated static array": lambda b: _truncate(
        max((b / "static_arrays").iterdir(), key=lambda f: f.stat().st_size)
    ),
    "a deleted binary": lambda b: (b / "main").unlink(),
    "a truncated binary": lambda b: _truncate(b / "main"),
    "a binary that is not executable": lambda b: (b / "main").chmod(0o644),
    "a truncated manifest": lambda b: _truncate(b / "manifest.json"),
}


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.slow
@needs_compiler
@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_build_is_rebuilt_and_gives_the_right_answers(cache, reference, damage):
    net, winners, build = _build(cache)
    assert np.array_equal(winners, reference)
    DAMAGE[damage](build)
    before = compiled.builds_made()
    again = ParallaxNetwork(SMALL, engine="standalone")  # a new network: from the cache
    compiled.CompiledRunner._loaded.clear()
    assert np.array_equal(again.run_batch(ALPHAS, BETAS).winner, reference), damage
    assert compiled.builds_made() == before + 1
    # The network built before the damage heals too (a run that starts a server or the
    # binary checks the files first).
    assert np.array_equal(net.run_batch(ALPHAS, BETAS).winner, reference)


@pytest.mark.slow
@needs_compiler
def test_a_binary_that_reports_an_error_and_exits_0_is_not_believed(cache, reference, monkeypatch):
    net, _, build = _build(cache)
    size = (build / "main").stat().st_size
    script = b'#!/bin/sh\necho "Error opening static array static_arrays/_static_array__array_pb_l1_l2__synaptic_pre"\nexit 0\n'
    (build / "main").write_bytes(
        script + b"#" * (size - len(script))
    )  # same size: only the run can tell
    (build / "main").chmod(0o755)
    assert np.array_equal(
        net.run_batch(ALPHAS, BETAS).winner, reference
    )  # rebuilt once, then right


@pytest.mark.slow
@needs_compiler
def test_a_build_that_fails_again_after_its_rebuild_names_its_folder(cache, monkeypatch):
    net, _, build = _build(cache)
    monkeypatch.setattr(
        compiled.CompiledRunner,
        "_run_once",
        lambda self, values: (_ for _ in ()).throw(compiled._BrokenBuild("exit code 0: Error")),
    )
    before = compiled.builds_made()
    with pytest.raises(RuntimeError, match=rf"{build}.*after a rebuild.*cx-bodysize cache clear"):
        net.run_batch(ALPHAS, BETAS)
    assert compiled.builds_made() == before + 1


# -- 2: short temporary space -------------------------------------------------------------
def test_short_shared_memory_falls_back_to_another_folder(monkeypatch):
    real = compiled.shutil.disk_usage

    def usage(path):
        u = real(path)
        return u._replace(free=12_000) if str(path).startswith("/dev/shm") else u

    monkeypatch.setattr(compiled.shutil, "disk_usage", usage)
    with compiled._run_folder(50_000) as tmp:
        assert not tmp.startswith("/dev/shm")


def test_no_folder_with_room_is_a_clear_error(monkeypatch):
    real = compiled.shutil.disk_usage
    monkeypatch.setattr(compiled.shutil, "disk_usage", lambda p: real(p)._replace(free=12_000))
    with pytest.raises(
        RuntimeError, match=r"no temporary folder has room.*needed.*12000 bytes free"
    ):
        compiled._run_folder(50_000)


def test_stale_run_folders_of_dead_processes_are_removed(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    root = Path(compiled._run_roots()[0])
    stale = root / f"cx_run_{dead.pid}_leftover"
    stale.mkdir()
    (stale / "g_inh.dat").write_bytes(b"x" * 100)
    mine = root / f"cx_run_{os.getpid()}_alive"
    mine.mkdir()
    compiled._clean_stale_run_folders.cache_clear()
    compiled._clean_stale_run_folders()
    assert not stale.exists() and mine.exists()
    mine.rmdir()


# -- 5: builders killed mid-build, old builds -----------------------------------------------
@pytest.mark.slow
@needs_compiler
def test_a_builder_killed_mid_build_leaves_no_orphan_and_its_folder_is_cleaned(cache):
    script = textwrap.dedent("""
        from cx_bodysize.pb import ParallaxNetwork, ParallaxParams
        ParallaxNetwork(ParallaxParams(n=9, gain_step=0.5), engine="standalone").run_batch([0.5], [0.7])
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], env=dict(os.environ))
    deadline = time.time() + 120
    while not compiled._stale_build_folders(cache) and time.time() < deadline:
        time.sleep(0.2)
    assert compiled._stale_build_folders(cache), "the build never started"
    time.sleep(1.0)
    proc.kill()
    proc.wait()
    time.sleep(1.0)
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(cache) not in ps, "an orphaned build child is still running"
    assert compiled.clear_cache() == 0
    assert compiled._stale_build_folders(cache) == []


def test_old_builds_are_pruned_by_age_and_size(cache):
    cache.mkdir(parents=True)
    now = time.time()
    for i, age_days in enumerate((1, 40, 2)):
        b = cache / f"{i:024x}"
        b.mkdir()
        (b / "manifest.json").write_text("{}")
        (b / "blob").write_bytes(b"x" * 1_000_000)
        os.utime(b, (now - age_days * 86400,) * 2)
    assert compiled.prune_cache(max_age_days=30, max_mb=100) == 1  # the 40-day-old one
    assert compiled.prune_cache(max_age_days=30, max_mb=1.5) == 1  # then the least recently used
    assert [b.name for b in compiled._builds(cache)] == [f"{0:024x}"]


def test_the_cache_command_shows_clears_and_prunes(cache, capsys):
    assert main(["cache", "info"]) == 0
    assert "0 builds" in capsys.readouterr().out
    assert main(["cache", "clear"]) == 0
    assert "removed 0 builds" in capsys.readouterr().out


# -- 6: no compiler, bad engine names ----------------------------------------------------------
def test_without_a_c_compiler_the_runtime_is_numpy_not_a_failing_cython(monkeypatch):
    monkeypatch.setattr(select, "_c_compiler_available", lambda: False)
    select._cython_works.cache_clear()
    try:
        assert engine.resolve_engine("runtime") == "numpy"
        with pytest.raises(ValueError, match="Cython target is unavailable"):
            engine.resolve_engine("cython")
    finally:
        select._cython_works.cache_clear()


@pytest.mark.parametrize(
    "argv, env, match",
    [
        (
            ["--engine", "standalone", "parallax", "--alpha", "0.5", "--beta", "0.7"],
            {"PATH": ""},
            "no C++ compiler",
        ),
        (
            ["parallax", "--alpha", "0.5", "--beta", "0.7"],
            {"CX_BODYSIZE_ENGINE": "bogus"},
            "CX_BODYSIZE_ENGINE must be one of",
        ),
    ],
)
def test_engine_problems_are_one_line_and_exit_2(argv, env, match, tmp_path):
    cmd = [sys.executable, "-m", "cx_bodysize.cli", *argv]
    # A home folder of its own: Brian2 logs a line at import when the machine's Cython cache
    # (~/.cython) is over its size limit (prefs.codegen.max_cache_dir_size, 1 GB).
    full_env = {**os.environ, "HOME": str(tmp_path), **env}
    r = subprocess.run(cmd, capture_output=True, text=True, env=full_env, timeout=120, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], r.stderr


# -- 7: one build for one binary -------------------------------------------------------------
def test_the_build_key_does_not_depend_on_the_interpreter_path(monkeypatch):
    spec = {"params": {"n": 8}, "batch": 1, "readout": None}
    key, env = compiled._key("cx_bodysize.pb:build_network", spec)
    assert "executable" not in env
    monkeypatch.setattr(sys, "executable", "/usr/bin/python3-elsewhere")
    assert compiled._key("cx_bodysize.pb:build_network", spec)[0] == key


# -- 4: a model that could not be loaded is never written ---------------------------------------
def test_a_model_with_an_invalid_state_is_not_saved(tmp_path):
    from cx_bodysize.model import BodySizeModel

    model = BodySizeModel(engine="numpy")
    model.v_th = math.nan
    with pytest.raises(ValueError, match="v_th must be a finite number"):
        model.save(tmp_path / "m.json")
    assert not (tmp_path / "m.json").exists()
    model.v_th, model.trials = 1.0, -1
    with pytest.raises(ValueError, match="trials"):
        model.save(tmp_path / "m.json")


# -- 9: inputs refused before any work ---------------------------------------------------------
@pytest.mark.parametrize(
    "alpha, beta, match",
    [
        (True, 1.2, "alpha must be a number"),
        ("0.5", 1.2, "alpha must be a number"),
        (0.5, np.array([1.2]), "beta must be a number"),
    ],
)
def test_estimate_refuses_what_is_not_an_angle(pb_net, alpha, beta, match):
    with pytest.raises(ValueError, match=match):
        pb_net.estimate(alpha, beta)


@pytest.mark.parametrize(
    "alphas, betas, match",
    [
        (np.array([[0.5], [0.6]]), np.array([0.7, 0.8]), "one-dimensional"),
        (np.array([0.5 + 1j, 0.6]), [0.7, 0.8], "real numbers"),
        ((a for a in (0.5, 0.6)), [0.7, 0.8], "array_like"),
        ({"a": 0.5}, [0.7], "array_like"),
        ([True, False], [0.7, 0.8], "real numbers"),
        (["0.5"], [0.7], "real numbers"),
    ],
)
def test_batches_refuse_shapes_and_types_they_would_have_mangled(pb_net, alphas, betas, match):
    with pytest.raises(ValueError, match=match):
        pb_net.run_batch(alphas, betas)


def test_a_readout_input_without_a_readout_is_refused(pb_net):
    with pytest.raises(ValueError, match="has no readout, so it takes no v_th"):
        pb_net.estimate(0.7, 0.9, v_th=1.0)


def test_scenes_and_configs_take_numpy_numbers_and_refuse_bad_ones():
    from robot_bridge.experiments.catch import CatchConfig
    from robot_bridge.scene import CatchScene

    assert CatchScene(ball_distance_m=np.int64(1)).initial_ball_distance_m == 1.0
    for field, value in (
        ("step_noise", -1.0),
        ("delta_v_th", 0.0),
        ("explore_prob", 1.5),
        ("test_hi_m", math.inf),
        ("test_step_m", True),
    ):
        with pytest.raises(ValueError, match=f"CatchConfig.{field}"):
            CatchConfig(**{field: value})


# -- 8: output folders --------------------------------------------------------------------
def test_an_empty_out_and_an_unwritable_plot_are_refused_before_any_work(tmp_path, capsys):
    assert main(["catch", "--balls", "1", "--out", ""]) == 2
    assert "empty path" in capsys.readouterr().err
    assert not (Path.cwd() / "summary.json").exists()
    assert (
        main(["parallax", "--alpha", "40", "--beta", "52", "--deg", "--plot", "/proc/x/raster.png"])
        == 2
    )
    err = capsys.readouterr()
    assert "raster" in err.err and "network k" not in err.out  # refused before the estimate


def test_result_files_have_the_users_usual_mode(tmp_path):
    from cx_bodysize.io import atomic_write_text

    old = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


# -- 10: signals and Brian2's banner ----------------------------------------------------------
@pytest.mark.slow
def test_sigterm_stops_a_run_like_ctrl_c_and_leaves_no_summary(tmp_path):
    out = tmp_path / "catch"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cx_bodysize.cli", "--engine", "numpy", "catch", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 300
    while time.time() < deadline:
        rows = out / "trials.csv"
        if rows.exists() and len(rows.read_text().splitlines()) > 2:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1].startswith("cx-bodysize: interrupted")
    assert not (out / "summary.json").exists()
    assert (out / "config.toml").exists() and len((out / "trials.csv").read_text().splitlines()) > 2


def test_a_refused_argument_is_not_reported_as_a_brian2_bug(tmp_path):
    code = "from cx_bodysize.pb import ParallaxNetwork\nParallaxNetwork(engine='numpy').estimate(True, 1.2)\n"
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    assert r.returncode == 1
    assert "ValueError: alpha must be a number" in r.stderr
    assert "Brian 2 encountered an unexpected error" not in r.stderr
    assert not list(tmp_path.glob("brian_debug_*"))


def test_resume_reruns_a_folder_of_other_settings_and_says_why(tmp_path):
    """3 (reproduce --resume): a 1-ball run in the no-tool folder is rerun, not reported."""
    from cx_bodysize import experiment
    from robot_bridge.experiments.catch import CatchConfig

    exp = experiment.get("catch")
    folder = tmp_path / "catch_no_tool"
    experiment.run_and_write(
        exp, CatchConfig(tool_length_m=0.12, balls=1, max_trials=3), 0, folder, figures=False
    )
    summary, why = experiment._same_run(folder, exp, 0, CatchConfig(tool_length_m=0.0))
    assert summary is None and why.startswith("its config differs")
    assert json.loads((folder / "summary.json").read_text())["config"]["balls"] == 1
