"""Passing under a lintel (issue 29): the physics decides contact, the helmet raises the
body's clearance, k grows with the lintel's height, and the two far-preferring neurons of
the experiment learn clearances that a wrong model would not.

The settings were chosen on the tuning seeds 0-9 and are reported on seeds 100-119
(docs/multiple_outputs.md); the slow test runs seed 300, which neither used.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cx_bodysize.geometry import parallax_ratio
from robot_bridge.opening import OpeningScene, true_clearance_m
from robot_bridge.tasks.base import network_angles
from robot_bridge.tasks.opening import OpeningConfig, OpeningEnv


@pytest.fixture(scope="module")
def clearances():
    bare, helmet = OpeningScene(0.45, 0), OpeningScene(0.45, 0, head_extension_m=0.06)
    return {
        (e, o): true_clearance_m(s, o)
        for e, s in ((0.0, bare), (0.06, helmet))
        for o in ("upright", "crouched")
    }


def _passes(h: float, option: str, helmet: float = 0.0) -> bool:
    scene = OpeningScene(h, 0, start_m=0.3, head_extension_m=helmet)
    scene.crouch()
    return scene.pass_through(option)


def test_the_physics_decides_contact_around_each_true_clearance(clearances):
    for option in ("upright", "crouched"):
        c = clearances[(0.0, option)]
        assert not _passes(c - 0.01, option) and _passes(c + 0.01, option)
    # The crouch lowers the body by centimetres, not millimetres; the helmet raises it by its height.
    assert clearances[(0.0, "upright")] - clearances[(0.0, "crouched")] > 0.03
    for option in ("upright", "crouched"):
        assert clearances[(0.06, option)] - clearances[(0.0, option)] == pytest.approx(
            0.06, abs=0.004
        )
    assert not _passes(clearances[(0.0, "upright")] + 0.01, "upright", helmet=0.06)


def test_k_grows_with_the_lintel_height_inside_the_networks_range():
    scene, ks = OpeningScene(0.4, 0), []
    for h in (0.37, 0.42, 0.47, 0.52, 0.55):
        scene.set_lintel(h, 0.9)
        scene.approach()
        alpha, beta, _ = scene.acquire_parallax()
        ks.append(parallax_ratio(*network_angles(alpha, beta)))
        assert scene.touching() is False  # the approach and the parallax never touch it
    assert np.all(np.diff(ks) > 0) and 1.0 < ks[0] and ks[-1] < 5.45
    helmet = OpeningScene(0.37, 0, head_extension_m=0.06)  # the lowest lintel, the helmet on
    helmet.approach()
    assert not helmet.touching()


def test_darwins_lintels_from_its_body_are_the_ones_the_task_was_built_with():
    from robot_bridge.opening import squat_top_m

    c = OpeningConfig()
    assert (c.lintel_min_m, c.lintel_max_m, c.test_lo_m, c.test_hi_m) == (0, 0, 0, 0)
    assert c.lintel_range_m == (0.37, 0.55) and c.test_range_m == (0.36, 0.56)
    assert np.array_equal(c.grid_m, np.round(np.arange(0.33, 0.5801, 0.01), 4))  # the old GRID
    given = OpeningConfig(lintel_min_m=0.37, lintel_max_m=0.55, test_lo_m=0.36, test_hi_m=0.56)
    assert np.array_equal(given.test_heights, c.test_heights) and given.grid_m.size == 26
    # The rule: a centimetre above the squat with the taller helmet, to the centimetre above;
    # the highest clearance (upright, the helmet) and 10% more, to the centimetre below.
    top = squat_top_m(c.robot_body, 0.06)
    clear = true_clearance_m(OpeningScene(0.45, 0, head_extension_m=0.06), "upright")
    assert 0.36 < top + 0.01 <= 0.37 and 0.55 <= 1.1 * clear < 0.56
    # Both helmets of the config count, so a run without the switch meets the same lintels.
    assert OpeningConfig(switch_helmet_at=0).lintel_range_m == (0.37, 0.55)
    assert OpeningConfig(lintel_max_m=0.5).lintel_range_m == (0.37, 0.5)


def test_op3s_lintels_follow_its_body_and_k_grows_inside_the_networks_range():
    c = OpeningConfig(body="robotis_op3")
    lo, hi = c.lintel_range_m
    assert (lo, hi) == (0.42, 0.63) and c.test_range_m == (0.41, 0.64)
    assert c.grid_m[0] == 0.38 and c.grid_m[-1] == 0.66
    body = c.robot_body
    bare, helmet = (OpeningScene(0.45, 0, head_extension_m=e, body=body) for e in (0, 0.06))
    # The range holds both clearances with either helmet; Darwin-OP2's ended below the highest.
    assert lo < true_clearance_m(bare, "crouched") - 0.03
    assert 0.55 < true_clearance_m(helmet, "upright") < hi / 1.05
    scene, ks = OpeningScene(lo, 0, body=body), []
    for h in np.linspace(lo, hi, 5):
        scene.set_lintel(float(h), 0.9)
        scene.approach()
        ks.append(parallax_ratio(*network_angles(*scene.acquire_parallax()[:2])))
        assert scene.touching() is False
    assert np.all(np.diff(ks) > 0) and 1.0 < ks[0] and ks[-1] < 5.45
    low = OpeningScene(lo, 0, head_extension_m=0.06, body=body)  # the lowest, the helmet on
    low.approach()
    assert not low.touching()


def test_the_pages_figures_of_the_bodies_lintels_are_the_physics():
    from pathlib import Path

    from robot_bridge.opening import squat_top_m

    page = (Path(__file__).resolve().parents[1] / "docs" / "multiple_outputs.md").read_text()
    para = page[page.index("Darwin-OP2: its squat with the 6 cm helmet") :]
    para = para[: para.index("\n\n")].replace("\n", " ")
    for name, title in (("darwin_op2", "Darwin-OP2"), ("robotis_op3", "ROBOTIS OP3")):
        c = OpeningConfig(body=name)
        top = squat_top_m(name, 0.06)
        clear = true_clearance_m(OpeningScene(0.45, 0, head_extension_m=0.06, body=name), "upright")
        (lo, hi), (tlo, thi), grid = c.lintel_range_m, c.test_range_m, c.grid_m
        cm = [f"{100 * x:.0f}" for x in (lo, hi, tlo, thi, grid[0], grid[-1])]
        text = (
            f"{title}: its squat with the 6 cm helmet reaches {100 * top:.1f} cm and its highest "
            f"clearance is {100 * clear:.1f} cm, so its "
            f"lintels are {cm[0]} to {cm[1]} cm, its test {cm[2]} to {cm[3]} cm and its grid "
            f"{cm[4]} to {cm[5]} cm"
        )
        assert text in para, text


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: OpeningConfig(lintel_min_m=-0.1), r"^OpeningConfig\.lintel_min_m must be >= 0"),
        (
            lambda: OpeningConfig(lintel_max_m=3.0),
            r"^OpeningConfig\.lintel_max_m must be >= 0 and < 2",
        ),
        (
            lambda: OpeningConfig(lintel_min_m=0.6),
            r"^OpeningConfig needs lintel_min_m < lintel_max_m, got 0\.6, 0\.55 \(lintel_max_m "
            r"from the body darwin_op2\)$",
        ),
        (
            lambda: OpeningConfig(test_hi_m=0.3),
            r"^OpeningConfig needs test_lo_m < test_hi_m, got 0\.36, 0\.3 \(test_lo_m from",
        ),
        (
            lambda: OpeningConfig(head_extension_m=-0.01),
            r"^OpeningConfig\.head_extension_m must be >= 0",
        ),
        (
            lambda: OpeningConfig(test_step_m=1e-9),
            r"^OpeningConfig has a test of more than 100,000 approaches",
        ),
        (lambda: OpeningScene(0.0), r"^OpeningScene\.lintel_height_m must be above the floor"),
        (lambda: OpeningScene(2.5), r"below the world's top \(2\.0 m\), got 2\.5$"),
        (
            lambda: OpeningScene(0.4, head_extension_m=-0.02),
            r"^OpeningScene\.head_extension_m must be >= 0",
        ),
    ],
)
def test_bad_input_is_one_line_before_any_work(make, match):
    with pytest.raises(ValueError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


def test_the_env_passes_gymnasiums_checks_and_is_registered():
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import robot_bridge.tasks  # noqa: F401  (registers the envs)

    config = OpeningConfig(lintels=3, switch_helmet_at=0)
    check_env(OpeningEnv(config), skip_render_check=True)
    env = gymnasium.make("cx_bodysize/Opening-v0", config=config)
    assert env.spec.max_episode_steps == OpeningConfig().lintels
    obs, info = env.reset(seed=5)
    assert env.action_space.n == 5 and obs[4] == 1.0 and 0.37 <= info["lintel_m"] <= 0.55
    _, reward, *_, after = env.step(0)  # turning back: no pass, nothing judged
    assert reward == 0.0 and after["success"] is None


def test_the_untrained_neurons_try_every_lintel_and_raising_v_th_raises_the_learned_clearance():
    from cx_bodysize.model import MultiOutputModel
    from cx_bodysize.output import DecisionParams
    from robot_bridge.experiments.opening import NAMES, learned_clearances

    c = OpeningConfig()
    grid = c.grid_m
    model = MultiOutputModel(
        NAMES, decision_params=DecisionParams(prefers="far"), plasticity=c.plasticity
    )
    learned = learned_clearances(model, c)
    assert all(v < c.lintel_range_m[0] for v in learned.values())  # fires for the whole range
    low = learned_clearances(model, c, np.array([1.5, 1.5]))
    high = learned_clearances(model, c, np.array([2.5, 2.5]))
    assert grid[0] < low["passes_upright"] < high["passes_upright"] - 0.03
    # A near-preferring neuron (the catch's) would fire for the low lintels instead.
    near = MultiOutputModel(NAMES, plasticity=c.plasticity)
    assert learned_clearances(near, c, np.array([1.5, 1.5]))["passes_upright"] == grid[0]


@pytest.mark.slow
def test_a_run_learns_both_clearances_and_adopts_the_helmet(tmp_path):
    from cx_bodysize.cli import main

    assert main(["opening", "--seed", "300", "--out", str(tmp_path), "--nwb"]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for name in ("passes_upright", "passes_crouched"):
        assert abs(s["error"][name]) <= 0.10, s["error"]
        assert abs(s["before_switch"]["error"][name]) <= 0.10
    assert s["approaches_to_adopt_upright"] <= 60 and s["approaches_to_adopt_crouched"] <= 60
    assert s["contacts"] > 0 and not math.isinf(s["learned_clearance_m"]["passes_upright"])
    assert {p.name for p in tmp_path.iterdir()} >= {
        "passes.csv",
        "curves.png",
        "model.json",
        "run.nwb",
    }
