"""The paper's central result in closed loop (Fig. 5, 8): seeds 0-4, with and without the tool."""

import functools
import math

import numpy as np
import pytest

from robot_bridge.experiments.catch import CatchConfig, ball_sequence, run_catch

SEEDS = range(5)


@functools.cache
def result(seed: int, tool: bool, noise_px: float = 0.0):
    config = CatchConfig(tool_length_m=0.12 if tool else 0.0, centroid_noise_px=noise_px)
    return run_catch(config, seed)


def settled(trace, tail=10, tol=0.2):
    """The last ``tail`` values of V_th lie within ``tol`` mV of each other."""
    t = np.asarray(trace[-tail:])
    return float(t.max() - t.min()) <= tol


def test_same_balls_with_and_without_tool():
    a = ball_sequence(3, 10, 0.4, 1.5)
    assert np.array_equal(a, ball_sequence(3, 10, 0.4, 1.5))
    assert not np.array_equal(a, ball_sequence(4, 10, 0.4, 1.5))
    assert np.all((a >= 0.4) & (a <= 1.5))


@pytest.mark.slow
@pytest.mark.parametrize("noise_px", [0.0, 0.5])
@pytest.mark.parametrize("seed", SEEDS)
def test_learns_the_reach_in_closed_loop(seed, noise_px):
    tool, no_tool = result(seed, True, noise_px), result(seed, False, noise_px)
    for r in (tool, no_tool):
        # Catching: all balls, in at most 100 trials.
        assert r["balls_caught"] == 10, r["trials"]
        assert r["trials"] <= 100
        # Learning: V_th rose from 0 and settled.
        assert r["v_th_final"] > r["v_th_start"]
        assert settled(r["v_th_trace"]), r["v_th_trace"][-10:]
        # Reach: the learned decision boundary, in metres on the ground. Eq. 3 moves V_th
        # in steps of 0.1 mV, and V_th stops moving once no ball falls between the learned
        # and the true boundary, so a run ends within a step or two of the true reach:
        # near the feet one step is about 2 cm, 10% of the reach without the tool. Over
        # seeds 0-12 single runs ended within 20% (docs/reproduction.md); the median over
        # runs is checked to 10% below.
        assert abs(r["learned_reach_m"] - r["true_reach_m"]) <= 0.25 * r["true_reach_m"]
        # Testing: the frozen model decides right on the grid.
        assert r["test_accuracy"] >= 0.9
    # A different body model with and without the tool: the paper's 1.9 > 1.5.
    assert no_tool["v_th_final"] > tool["v_th_final"]
    assert tool["true_reach_m"] > no_tool["true_reach_m"]


@pytest.mark.slow
@pytest.mark.parametrize("tool", [True, False])
def test_learned_reach_is_right_to_ten_percent_over_seeds(tool):
    runs = [result(seed, tool, noise) for seed in SEEDS for noise in (0.0, 0.5)]
    errors = [(r["learned_reach_m"] - r["true_reach_m"]) / r["true_reach_m"] for r in runs]
    assert abs(float(np.median(errors))) <= 0.10, errors


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_relearns_when_the_tool_is_removed(seed):
    trained = result(seed, True).model
    model = trained.copy()
    v_before = model.v_th
    r = run_catch(
        CatchConfig(tool_length_m=0.0, max_trials=30), seed + 100, model=model, figures=False
    )
    assert r["v_th_start"] == pytest.approx(v_before)
    assert max(r["v_th_trace"][:30]) > v_before + 0.2


def test_every_trial_is_recorded_and_learning_uses_only_the_camera(tmp_path):
    r = run_catch(CatchConfig(tool_length_m=0.12, balls=2, max_trials=40), 11, tmp_path)
    rows = r.trial_rows
    assert len(rows) == r["trials"]
    lines = (tmp_path / "trials.csv").read_text().splitlines()
    assert len(lines) == r["trials"] + 1
    for row in rows:
        if row["outcome"] == "incorrect_attempt":
            assert row["fired"] and row["success"] is False
        if row["outcome"] == "correct_attempt":
            assert row["success"] is True
    # V_th rises only by failed attempts and falls only by successful explorations.
    v = [r["v_th_start"]] + [row["v_th"] for row in rows]
    for row, before, after in zip(rows, v[:-1], v[1:], strict=True):
        step = round(after - before, 9)
        expected = {"incorrect_attempt": 0.1, "incorrect_give_up": -0.1}.get(row["outcome"], 0.0)
        assert step == pytest.approx(expected)
    for name in (
        "summary.json",
        "config.toml",
        "model.json",
        "threshold.png",
        "events.png",
        "test.png",
        "decision_raster.png",
    ):
        assert (tmp_path / name).stat().st_size > 100
    assert math.isfinite(r["true_reach_m"])


def test_an_interrupted_run_keeps_its_trials_and_writes_no_summary(tmp_path, monkeypatch):
    from robot_bridge import loop as loop_module

    real_step = loop_module.CatchLoop.step
    calls = {"n": 0}

    def step(self):
        if calls["n"] == 3:
            raise KeyboardInterrupt
        calls["n"] += 1
        return real_step(self)

    monkeypatch.setattr(loop_module.CatchLoop, "step", step)
    with pytest.raises(KeyboardInterrupt):
        run_catch(CatchConfig(tool_length_m=0.12, balls=2), 0, tmp_path)
    assert not (tmp_path / "summary.json").exists()
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 1 + 3
