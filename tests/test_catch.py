"""The paper's central result in closed loop (Fig. 5, 8), checked run by run.

The loop's settings were chosen on the tuning seeds 0-9 and docs/reproduction.md reports
seeds 100-119; the slow tests here check seeds 200-204, which neither used.
"""

import functools
import math

import numpy as np
import pytest

from robot_bridge.experiments.catch import CatchConfig, ball_sequence, run_catch

SEEDS = range(200, 205)  # neither the tuning seeds (0-9) nor the reported ones (100-119)


@functools.cache
def result(seed: int, tool: float, noise_px: float = 0.5):
    config = CatchConfig(tool_length_m=tool, centroid_noise_px=noise_px)
    return run_catch(config, seed, figures=False)


def settled(trace, tail=10, steps=2):
    """The last ``tail`` values of V_th lie within ``steps`` of Eq. 3's step of each other
    (V_th is a sum of the config's ``delta_v_th`` steps, plus a rounding error)."""
    t = np.asarray(trace[-tail:])
    return float(t.max() - t.min()) <= steps * CatchConfig().delta_v_th + 1e-9


def test_same_balls_with_and_without_tool():
    a = ball_sequence(3, 10, 0.4, 1.5)
    assert np.array_equal(a, ball_sequence(3, 10, 0.4, 1.5))
    assert not np.array_equal(a, ball_sequence(4, 10, 0.4, 1.5))
    assert np.all((a >= 0.4) & (a <= 1.5))


TOOLS = (0.0, 0.06, 0.12)


@pytest.mark.slow
@pytest.mark.parametrize("tool", TOOLS)
@pytest.mark.parametrize("seed", SEEDS)
def test_learns_the_reach_in_every_unseen_run(seed, tool):
    """Catches a model that never learns (V_th stays), one that drifts (V_th unsettled), a
    boundary far from the body's reach, and a test accuracy no better than a model that
    never (or always) reaches: on this grid never reaching already scores 0.84 without the
    tool, so a fixed 0.9 barely tells them apart."""
    r = result(seed, tool)
    # Catching: all balls.
    assert r["balls_caught"] == 10, r["trials"]
    # Learning: V_th rose from 0 and settled.
    assert r["v_th_final"] > r["v_th_start"]
    assert settled(r["v_th_trace"]), r["v_th_trace"][-10:]
    # Reach: the learned decision boundary, in metres on the ground. Every run ends within
    # about three steps of Eq. 3 of the true reach (one 0.05 mV step is at most about 5% of
    # the shortest reach, docs/reproduction.md), and nine in ten within 10% (below).
    assert abs(r["learned_reach_error"]) <= 0.15, (r["learned_reach_m"], r["true_reach_m"])
    # Testing: the frozen model decides right on the grid, and it closes at least half of
    # the gap that the better of the never-reach and always-reach baselines leaves.
    test = r.data["test"]
    keep = np.abs(test["grid_m"] - r["true_reach_m"]) > CatchConfig().test_exclusion_m
    reachable = test["reachable"][keep]
    baseline = max(float(np.mean(reachable)), float(np.mean(~reachable)))
    assert r["test_accuracy"] >= baseline + 0.5 * (1 - baseline), (r["test_accuracy"], baseline)


@pytest.mark.slow
def test_nine_in_ten_unseen_runs_learn_the_reach_within_ten_percent():
    errors = np.array(
        [result(seed, tool)["learned_reach_error"] for seed in SEEDS for tool in TOOLS]
    )
    assert np.mean(np.abs(errors) <= 0.10) >= 0.9, errors
    # Pooled over the tools: five seeds per tool are too few for a median per tool (without
    # the tool one step of Eq. 3 either side of the best V_th is about 7%); the 20-seed
    # medians per tool are in docs/reproduction.md.
    assert np.median(np.abs(errors)) <= 0.05, errors


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_a_different_body_model_with_and_without_the_tool(seed):
    tool, no_tool = result(seed, 0.12), result(seed, 0.0)
    assert no_tool["v_th_final"] > tool["v_th_final"]  # the paper's 1.9 > 1.5
    assert tool["true_reach_m"] > no_tool["true_reach_m"]
    assert tool["ball_distances_m"] == no_tool["ball_distances_m"]  # the same balls


@pytest.mark.slow
@pytest.mark.parametrize("before, after", [(0.0, 0.12), (0.12, 0.0)])
@pytest.mark.parametrize("seed", [200, 201])
def test_a_tool_given_is_adopted_and_a_tool_taken_is_given_up(seed, before, after):
    config = CatchConfig(
        tool_length_m=before,
        switch_tool_length_m=after,
        switch_tool_at_ball=10,
        balls=25,
        max_trials=400,
        centroid_noise_px=0.5,
    )
    r = run_catch(config, seed, figures=False)
    sw = r["switch"]
    assert sw["true_reach_after_m"] != pytest.approx(sw["true_reach_before_m"], abs=0.05)
    # The learned reach moved to the new body's within 60 catching attempts (the paper's
    # trials), by the lowering branch of Eq. 3 when the tool was given, the raising one when
    # it was taken, and stayed there.
    assert sw["attempts_to_adopt"] is not None and sw["attempts_to_adopt"] <= 60, sw[
        "attempts_to_adopt"
    ]
    assert abs(r["learned_reach_error"]) <= 0.10
    rows = r.trial_rows[sw["at_trial"] :]
    branch = "incorrect_give_up" if after > before else "incorrect_attempt"
    assert sum(row["outcome"] == branch for row in rows) >= 3


def test_every_trial_is_recorded_and_learning_uses_only_the_camera(tmp_path):
    config = CatchConfig(tool_length_m=0.12, balls=2, max_trials=40)
    r = run_catch(config, 11, tmp_path)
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
        dv = config.plasticity.delta_v_th
        expected = {"incorrect_attempt": dv, "incorrect_give_up": -dv}.get(row["outcome"], 0.0)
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
    from robot_bridge.tasks.catch import CatchEnv

    real_step = CatchEnv.step
    calls = {"n": 0}

    def step(self, action):
        if calls["n"] == 3:
            raise KeyboardInterrupt
        calls["n"] += 1
        return real_step(self, action)

    monkeypatch.setattr(CatchEnv, "step", step)
    with pytest.raises(KeyboardInterrupt):
        run_catch(CatchConfig(tool_length_m=0.12, balls=2), 0, tmp_path)
    assert not (tmp_path / "summary.json").exists()
    assert len((tmp_path / "trials.csv").read_text().splitlines()) == 1 + 3
