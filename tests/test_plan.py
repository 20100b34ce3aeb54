"""The n-step plan on the robot: several output neurons, each learned from its own reaches.

The plan's settings (balls, explore_prob) were chosen on the tuning seeds 0-9 and are
reported on seeds 100-119 (docs/reproduction.md); the slow tests here check seeds 200-202,
which neither used.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from cx_bodysize.cli import main
from cx_bodysize.model import MultiOutputModel
from robot_bridge.experiments.plan import PlanConfig, neuron_names, run_plan
from robot_bridge.loop import PlanLoop
from robot_bridge.scene import CatchScene

SEEDS = (200, 201, 202)


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    config = PlanConfig(balls=3, test_balls=1, compare_single=False, plan_steps=2)
    return run_plan(config, seed=5, out_dir=out, figures=False), out


def test_a_short_plan_writes_its_rows_model_and_summary(short):
    r, out = short
    s = json.loads((out / "summary.json").read_text())
    assert s["neurons"] == ["steps0", "steps1", "steps2"] and s["steps"] == [0, 1, 2]
    assert (out / "plan.csv").is_file() and (out / "model.json").is_file()
    rows = r.trial_rows
    assert len(rows) == s["trials"] and s["balls_caught"] == 3
    # Every V_th in the summary is the model's, and each changed only by its own outcomes.
    # (summary.json holds 12 significant digits; model.json the exact floats.)
    model = MultiOutputModel.load(out / "model.json", names=s["neurons"])
    assert model.v_th == pytest.approx(s["v_th_final"], rel=1e-11)
    for name in s["neurons"]:
        ups = sum(r["neuron"] == name and r["outcome"] == "incorrect_attempt" for r in rows)
        downs = sum(r["neuron"] == name and r["outcome"] == "incorrect_give_up" for r in rows)
        assert s["v_th_final"][name] == pytest.approx(
            PlanConfig().plasticity.delta_v_th * (ups - downs)
        )
    # The learned boundaries are the model's, converted through the body's k(d).
    assert s["boundary_k"] == pytest.approx(model.boundary_k(), rel=1e-11)
    # A plan reach walks its neuron's steps first.
    for row in rows:
        if row["neuron"] and not row["explore"]:
            assert row["plan_steps"] == int(row["neuron"][-1])
            assert row[f"fired_{row['neuron']}"]


def test_the_plan_reaches_after_the_steps_of_the_first_firing_neuron():
    model = MultiOutputModel(neuron_names(2), engine="numpy", seed=0)
    model.v_th = {"steps0": 5.0, "steps1": 5.0, "steps2": 0.0}  # only steps2 fires
    scene = CatchScene(0.12, 0.39, seed=0, step_noise=0.0)
    loop = PlanLoop(scene, model, (0, 1, 2), learn=False)
    x0 = scene.robot.toe_x()
    row = loop.step()
    assert row["neuron"] == "steps2" and row["plan_steps"] == 2 and row["attempted"]
    assert row["walked_m"] == pytest.approx(2 * scene.behaviour.step_length_m)
    assert scene.robot.toe_x() - x0 >= row["walked_m"] - 1e-9
    assert row["success"]  # 0.39 m lies within the 12 cm tool's reach after two steps


@pytest.mark.parametrize(
    "settings, match",
    [
        (["--plan-steps", "-1"], "plan_steps"),
        (["--set", "switch_tool_at_ball=2", "--balls", "3"], "switch_tool_at_ball"),
        (["--set", "test_balls=0"], "test_balls"),
    ],
)
def test_bad_plans_are_refused_in_one_line_before_any_work(tmp_path, capsys, settings, match):
    out = tmp_path / "out"
    assert main(["plan", *settings, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (out / "plan.csv").exists()


def test_a_model_file_of_other_neurons_is_refused_before_the_run(tmp_path, capsys):
    path = MultiOutputModel(("a", "b"), engine="numpy").save(tmp_path / "m.json")
    out = tmp_path / "out"
    assert main(["plan", "--set", f"init_model={path}", "--out", str(out)]) == 2
    assert "holds the output neurons ['a', 'b']" in capsys.readouterr().err
    assert not (out / "plan.csv").exists()


def test_plan_steps_must_fit_the_neurons():
    model = MultiOutputModel(neuron_names(1), engine="numpy")
    scene = CatchScene(0.0, 0.5, seed=0)
    for steps, match in (((0,), "one step count"), ((1, 0), "increase"), ((0, -1), ">= 0")):
        with pytest.raises(ValueError, match=match):
            PlanLoop(scene, model, steps)


@pytest.fixture(scope="module")
def unseen():
    return {seed: run_plan(PlanConfig(), seed=seed, figures=False).summary for seed in SEEDS}


@pytest.mark.slow
def test_every_neuron_learns_its_boundary_on_unseen_seeds(unseen):
    errors = np.array([list(s["boundary_error"].values()) for s in unseen.values()])
    assert np.mean(np.abs(errors) <= 0.10) >= 0.9, errors
    for s in unseen.values():
        assert s["boundaries_ordered"], s["learned_boundary_m"]
        assert s["balls_caught"] == s["balls"]


@pytest.mark.slow
def test_after_learning_the_plan_needs_fewer_decisions_than_one_neuron(unseen):
    for seed, s in unseen.items():
        assert s["test"]["balls_caught"] == s["single"]["test"]["balls_caught"] == 10, seed
        assert s["test_decisions_per_ball"] < s["single_test_decisions_per_ball"], seed
