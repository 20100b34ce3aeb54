"""The ecosystem: NWB files that pass nwbinspector and read back, Neo blocks Elephant takes,
and Gymnasium environments that pass Gymnasium's checker."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cx_bodysize.cli import main
from cx_bodysize.experiment import run_and_write

ROOT = Path(__file__).resolve().parents[1]


def _inspect(path):
    from nwbinspector import Importance

    from cx_bodysize.io import inspect_nwb

    messages = inspect_nwb(path)
    worst = (Importance.CRITICAL, Importance.ERROR, Importance.BEST_PRACTICE_VIOLATION)
    bad = [m for m in messages if m.importance in worst]
    return bad, messages


def _read(path):
    from pynwb import NWBHDF5IO

    io = NWBHDF5IO(str(path), "r")
    return io, io.read()


@pytest.fixture(scope="module")
def catch_run(tmp_path_factory):
    from robot_bridge.experiments.catch import CatchConfig

    out = tmp_path_factory.mktemp("catch")
    r = run_and_write("catch", CatchConfig(balls=2, max_trials=40), 3, out, figures=False, nwb=True)
    return r, out


def test_a_catch_run_writes_an_nwb_file_that_passes_the_inspector(catch_run):
    _, out = catch_run
    bad, _ = _inspect(out / "run.nwb")
    assert bad == [], [str(m) for m in bad]


def test_the_catch_nwb_file_reads_back_to_the_same_trials_and_spikes(catch_run):
    r, out = catch_run
    io, nwb = _read(out / "run.nwb")
    try:
        trials = nwb.trials.to_dataframe()
        rows = r.trial_rows
        assert len(trials) == len(rows)
        np.testing.assert_allclose(trials["v_th"], [row["v_th"] for row in rows])
        np.testing.assert_allclose(trials["distance_m"], [row["distance_m"] for row in rows])
        assert list(trials["outcome"]) == [row["outcome"] for row in rows]
        # Booleans as booleans: success is False where there was no attempt.
        for column in ("fired", "attempted", "success"):
            assert trials[column].dtype == bool, column
        assert list(trials["success"]) == [row["success"] is True for row in rows]
        assert not trials["success"][~trials["attempted"]].any()
        assert (~trials["attempted"]).any()  # the run has trials without an attempt
        assert (trials["stop_time"] > trials["start_time"]).all()
        units = nwb.units.to_dataframe()
        assert set(units["layer"]) == {"pb_layer1", "pb_layer2", "decision"}
        # Every decision's layer-2 spikes are there, in session time.
        n_l2 = sum(d.estimate.layer2_spikes[0].size for _, d in r.decisions)
        assert sum(len(s) for s in units[units["layer"] == "pb_layer2"]["spike_times"]) == n_l2
        t_first, d_first = r.decisions[0]
        i2, t2 = d_first.estimate.layer2_spikes
        unit = units[(units["layer"] == "pb_layer2") & (units["index"] == int(i2[0]))].iloc[0]
        assert np.isclose(unit["spike_times"], t_first + t2[0] / 1e3).any()
        v_th = nwb.processing["learning"]["V_th"]
        assert v_th.unit == "mV" and len(v_th.data) == len(rows)
        assert "tool_length_m" in nwb.experiment_description and nwb.session_id == "catch-seed3"
    finally:
        io.close()


def test_the_inspector_reports_on_a_catch_file_what_the_docs_say(catch_run):
    """Plain nwbinspector (no check skipped): the only CRITICAL and BEST_PRACTICE_VIOLATION
    messages are the two checks a simulated robot cannot honestly satisfy, each named in
    docs/ecosystem.md with its reason and skipped by inspect_nwb; the README claims no pass."""
    from nwbinspector import Importance, inspect_nwbfile

    from cx_bodysize.io import NWB_INSPECTOR_IGNORE

    _, out = catch_run
    messages = list(inspect_nwbfile(nwbfile_path=str(out / "run.nwb")))
    found = {(m.check_function_name, m.importance.name) for m in messages}
    worst = {(c, i) for c, i in found if i != Importance.BEST_PRACTICE_SUGGESTION.name}
    assert worst == {
        ("check_subject_age", "CRITICAL"),
        ("check_subject_species_exists", "BEST_PRACTICE_VIOLATION"),
    }
    assert {c for c, _ in worst} == set(NWB_INSPECTOR_IGNORE)
    page = (ROOT / "docs" / "ecosystem.md").read_text()
    section = page.split("**The inspector.**", 1)[1].split("\n\n", 1)[0]
    for check in {c for c, _ in found}:
        assert f"`{check}`" in section, check
    assert "nwbinspector out/catch/run.nwb" in section  # the command the claim comes from
    readme = (ROOT / "README.md").read_text()
    nwb = readme.split("## NWB, Neo and Gymnasium", 1)[1].split("\n## ", 1)[0]
    assert "pass" not in nwb and "age" in nwb and "species" in nwb


def test_a_gap_run_writes_an_nwb_file_that_passes_and_reads_back(tmp_path):
    from cx_bodysize.fly.experiment import GapConfig
    from cx_bodysize.fly.rearing import DevelopmentParams

    config = GapConfig(flies=2, test_trials=1, development=DevelopmentParams(trials=3))
    r = run_and_write("gap", config, 1, tmp_path, figures=False, nwb=True)
    bad, _ = _inspect(tmp_path / "run.nwb")
    assert bad == [], [str(m) for m in bad]
    io, nwb = _read(tmp_path / "run.nwb")
    try:
        trials = nwb.trials.to_dataframe()
        assert len(trials) == r["rows"]["attempts"]  # one row per approach
        assert set(trials["condition"]) == set(r["conditions"])
        assert "light_small" in nwb.processing["learning"].data_interfaces
        assert "nominal" in nwb.notes
    finally:
        io.close()


def test_nwb_into_a_folder_that_cannot_be_made_is_refused_before_the_run(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "run"
    assert main(["catch", "--balls", "2", "--nwb", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "a_file" in err
    assert not out.exists()


def test_nwb_without_pynwb_names_the_extra_before_the_run(tmp_path, monkeypatch):
    import sys

    from robot_bridge.experiments.catch import CatchConfig

    monkeypatch.setitem(sys.modules, "pynwb", None)  # import pynwb now raises ImportError
    with pytest.raises(ImportError, match=r"cx_bodysize\[nwb\]"):
        run_and_write("catch", CatchConfig(balls=2), 0, tmp_path / "out", nwb=True)
    assert not (tmp_path / "out").exists()


def test_an_experiment_without_nwb_export_says_so_before_the_run(tmp_path):
    from dataclasses import dataclass

    from cx_bodysize import experiment
    from cx_bodysize.validation import Validated

    @dataclass(frozen=True)
    class C(Validated):
        """Nothing."""

    class Plain(experiment.Experiment):
        name = "plain_nwb_test"
        config_type = C
        title = "no NWB"

        def run(self, config, seed, ctx):  # pragma: no cover - never reached
            raise AssertionError("ran")

    experiment.register(Plain(), replace=True)
    with pytest.raises(ValueError, match="plain_nwb_test.*no NWB export"):
        run_and_write("plain_nwb_test", C(), 0, tmp_path, nwb=True)


# -- Neo and Elephant ---------------------------------------------------------------------
def test_a_decision_becomes_a_neo_block_that_elephant_takes(pb_net):
    import quantities as pq
    from elephant.statistics import isi, mean_firing_rate

    from cx_bodysize.io import to_neo

    est = pb_net.estimate(0.7, 0.9)
    block = to_neo(
        {"pb_layer1": est.layer1_spikes, "pb_layer2": est.layer2_spikes},
        t_stop_ms=pb_net.params.window_ms,
        sizes={"pb_layer1": pb_net.params.n, "pb_layer2": pb_net.params.n},
    )
    trains = block.segments[0].spiketrains
    assert len(trains) == 2 * pb_net.params.n
    assert all(t.units == pq.ms for t in trains)
    layer2 = [t for t in trains if t.annotations["population"] == "pb_layer2"]
    assert sum(len(t) for t in layer2) == est.layer2_spikes[0].size
    # Elephant works on them: its rate of the busiest train is the count over the window.
    busiest = max(trains, key=len)
    rate = mean_firing_rate(busiest).rescale(pq.Hz).magnitude
    assert rate == pytest.approx(len(busiest) / (pb_net.params.window_ms / 1e3))
    assert len(isi(busiest)) == len(busiest) - 1


def test_to_neo_takes_what_a_decision_holds(catch_run):
    """Decision.output_spikes holds times alone (one neuron); the PB layers (indices, times)."""
    r, _ = catch_run
    from cx_bodysize.io import to_neo

    window = r.model.pb_params.window_ms
    fired = next(d for _, d in r.decisions if d.output_spikes.size)
    block = to_neo(
        {"decision": fired.output_spikes, "pb_layer2": fired.estimate.layer2_spikes},
        t_stop_ms=window,
        sizes={"decision": 1, "pb_layer2": r.model.pb_params.n},
    )
    (decision,) = block.groups[0].spiketrains
    np.testing.assert_allclose(decision.magnitude, np.sort(fired.output_spikes))
    assert decision.annotations == {"population": "decision", "index": 0}
    layer2 = block.groups[1].spiketrains
    assert sum(len(t) for t in layer2) == fired.estimate.layer2_spikes[0].size
    with pytest.raises(ValueError, match=r"decision: give \(indices, times in ms\)"):
        to_neo({"decision": np.zeros((2, 2, 2))}, t_stop_ms=window)
    with pytest.raises(ValueError, match="3 indices for 2 times"):
        to_neo({"decision": (np.array([0, 0, 1]), np.array([1.0, 2.0]))}, t_stop_ms=window)


def test_to_neo_refuses_an_empty_run_and_late_spikes():
    from cx_bodysize.io import to_neo

    with pytest.raises(ValueError, match="no spikes|has none"):
        to_neo({"pb_layer2": (np.array([], int), np.array([]))}, t_stop_ms=50.0)
    with pytest.raises(ValueError, match="after t_stop_ms"):
        to_neo({"pb_layer2": (np.array([1]), np.array([60.0]))}, t_stop_ms=50.0)


# -- Gymnasium ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_config():
    from robot_bridge.experiments.catch import CatchConfig

    return CatchConfig(balls=2, max_trials=40, centroid_noise_px=0.5)


def test_the_catch_env_is_registered_and_passes_the_checker(small_config):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import robot_bridge.envs  # noqa: F401 - registers

    env = gym.make("cx_bodysize/Catch-v0", config=small_config)
    check_env(env.unwrapped, skip_render_check=True)


def _play(env, agent, seed, v_th_of):
    """One episode of ``agent`` in ``env``: each step's outcome (``no_parallax`` for
    none), V_th after it (``v_th_of(agent.model)``) and reward."""
    obs, info = env.reset(seed=seed)
    outcomes, v_th, rewards = [], [], []
    done = False
    while not done:
        action = agent.act(obs, info, env)
        obs, reward, terminated, truncated, info = env.step(action)
        outcome = agent.observe(reward, info)
        outcomes.append(outcome.value if outcome is not None else "no_parallax")
        v_th.append(v_th_of(agent.model))
        rewards.append(reward)
        done = terminated or truncated
    return outcomes, v_th, rewards


def test_the_cx_agent_makes_the_trials_of_run_catch(small_config):
    from robot_bridge.envs import CatchEnv, CXAgent
    from robot_bridge.experiments.catch import run_catch

    seed = 5
    result = run_catch(small_config, seed, figures=False)
    reference = result.trial_rows
    env, agent = CatchEnv(small_config), CXAgent()
    outcomes, v_th, rewards = _play(env, agent, seed, lambda model: model.v_th)
    assert outcomes == [r["outcome"] for r in reference]
    assert v_th == [r["v_th"] for r in reference]
    # a reward of 1 for every ball the run caught (within its max_trials)
    assert sum(r == 1.0 for r in rewards) == result.summary["balls_caught"] >= 1


def _refuses_bad_input(env_class, good_config, *, action, seed, config):
    """A step before reset, the bad ``action`` and ``seed``, and a ``config`` that is a
    dict, not the env's config class, are each refused with an error that says so."""
    env = env_class(good_config)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be"):
        env.step(action)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=seed)
    with pytest.raises(TypeError, match=type(good_config).__name__):
        env_class(config=config)


def test_the_env_follows_gymnasiums_conventions(small_config):
    from robot_bridge.envs import CatchEnv

    _refuses_bad_input(CatchEnv, small_config, action=7, seed=-1, config={"balls": 2})
    with pytest.raises(ValueError, match="render_mode"):
        CatchEnv(small_config, render_mode="human")


@pytest.fixture(scope="module")
def gap_config():
    from robot_bridge.experiments.gap_robot import GapRobotConfig

    return GapRobotConfig(gaps=12, test_max_m=0.1, test_step_m=0.1, test_repeats=1)


def test_the_gap_env_is_registered_and_passes_the_checker(gap_config):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import robot_bridge.envs  # noqa: F401 - registers

    env = gym.make("cx_bodysize/GapCross-v0", config=gap_config)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.render_mode is None


def test_the_gap_agent_makes_the_decisions_of_run_gap_robot(gap_config):
    from robot_bridge.envs import GapCXAgent, GapEnv
    from robot_bridge.experiments.gap_robot import run_gap_robot

    seed = 4
    rows = run_gap_robot(gap_config, seed, figures=False).trial_rows
    reference = [r for r in rows if r["phase"] == "learn"]
    env, agent = GapEnv(gap_config), GapCXAgent()
    outcomes, v_th, rewards = _play(env, agent, seed, lambda model: model.v_th["passable"])
    assert outcomes == [r["outcome"] for r in reference]
    assert v_th == [r["v_th"] for r in reference]
    assert rewards == [
        0.0 if r["success"] is None else (1.0 if r["success"] else -1.0) for r in reference
    ]


def test_the_gap_env_refuses_bad_input(gap_config):
    from robot_bridge.envs import GapEnv

    _refuses_bad_input(GapEnv, gap_config, action=3, seed=1.5, config={"gaps": 2})


# -- the page ------------------------------------------------------------------------------
def test_the_examples_of_docs_ecosystem_run(tmp_path, monkeypatch):
    import pathlib
    import re

    page = pathlib.Path(__file__).resolve().parents[1] / "docs" / "ecosystem.md"
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 4
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(page), "exec"), namespace)
    assert (tmp_path / "out" / "catch" / "run.nwb").is_file()


def test_a_gap_robot_run_writes_an_nwb_file_that_passes_and_reads_back(tmp_path):
    from robot_bridge.experiments.gap_robot import GapRobotConfig

    config = GapRobotConfig(gaps=4, test_max_m=0.1, test_step_m=0.1, test_repeats=1)
    r = run_and_write("gap_robot", config, 2, tmp_path, figures=False, nwb=True)
    bad, _ = _inspect(tmp_path / "run.nwb")
    assert not bad, bad
    io, nwb = _read(tmp_path / "run.nwb")
    try:
        trials = nwb.trials.to_dataframe()
        assert len(trials) == len(r.trial_rows)
        assert list(trials["gap_m"]) == pytest.approx([row["gap_m"] for row in r.trial_rows])
        units = nwb.units.to_dataframe()
        passable = units[units["layer"] == "passable"]
        assert len(passable) == 1
        fired = sum(bool(row["fired"]) for row in r.trial_rows)
        assert (len(passable["spike_times"].iloc[0]) > 0) == (fired > 0)
    finally:
        io.close()


def test_a_plan_run_writes_an_nwb_file_with_every_output_neuron(tmp_path):
    from robot_bridge.experiments.plan import PlanConfig

    config = PlanConfig(balls=2, test_balls=1, compare_single=False, plan_steps=1)
    r = run_and_write("plan", config, 5, tmp_path, figures=False, nwb=True)
    bad, _ = _inspect(tmp_path / "run.nwb")
    assert not bad, bad
    io, nwb = _read(tmp_path / "run.nwb")
    try:
        trials = nwb.trials.to_dataframe()
        assert len(trials) == len(r.trial_rows)
        assert list(trials["v_th_steps1"]) == pytest.approx(
            [x["v_th_steps1"] for x in r.trial_rows]
        )
        units = nwb.units.to_dataframe()
        assert set(units["layer"]) == {"pb_layer1", "pb_layer2", "steps0", "steps1"}
        for name in ("steps0", "steps1"):
            n_spikes = sum(d.output_spikes[name].size for _, d in r.decisions)
            assert len(units[units["layer"] == name]["spike_times"].iloc[0]) == n_spikes
        assert set(nwb.processing["learning"].data_interfaces) == {"V_th_steps0", "V_th_steps1"}
    finally:
        io.close()


def test_a_parallax_run_writes_an_nwb_file_of_its_cases(tmp_path):
    from cx_bodysize.accuracy import AccuracyConfig

    r = run_and_write("parallax", AccuracyConfig(n=12), 0, tmp_path, figures=False, nwb=True)
    bad, _ = _inspect(tmp_path / "run.nwb")
    assert not bad, bad
    io, nwb = _read(tmp_path / "run.nwb")
    try:
        trials = nwb.trials.to_dataframe()
        assert len(trials) == 12
        assert list(trials["k"]) == pytest.approx(list(r.batch.k), nan_ok=True)
        units = nwb.units.to_dataframe()
        n_winners = int(sum(w >= 0 for w in r.batch.winner))
        assert sum(len(s) for s in units["spike_times"]) == n_winners
    finally:
        io.close()
