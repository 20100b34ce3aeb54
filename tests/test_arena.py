"""The top-view arena and the arena run (paper Fig. 5a, 7, 8a)."""

import json
import math

import numpy as np
import pytest

from robot_bridge.arena import ArenaParams, TopViewArena
from robot_bridge.experiments.arena import ArenaConfig, run_arena


def test_camera_sees_only_balls_in_its_58_degree_field():
    a = TopViewArena(ArenaParams(azimuth_noise_px=0.0), pose=(1.0, 1.0, 0.0), seed=0)
    ahead = a.add_ball(1.5, 1.1)
    a.add_ball(1.0, 1.8)  # 90 deg to the left
    seen = a.look()
    assert [s.ball for s in seen] == [ahead]
    assert seen[0].azimuth == pytest.approx(math.atan2(0.1, 0.5), abs=1e-9)


def test_turn_and_walk_move_the_pose():
    a = TopViewArena(pose=(1.0, 1.0, 0.0), seed=1)
    turned = a.turn(9)
    assert math.degrees(turned) == pytest.approx(90, abs=15)
    walked = a.walk(10)
    assert walked == pytest.approx(0.25, rel=0.15)
    assert a.y > 1.2 and abs(a.x - 1.0) < 0.1


@pytest.mark.parametrize(
    "pos", [(2.5, 1.0), (-0.1, 0.5), (1.0, 2.01), (math.nan, 1.0), (1.0, math.inf)]
)
def test_ball_outside_the_arena_raises(pos):
    a = TopViewArena(seed=0)
    with pytest.raises(ValueError, match="arena|finite"):
        a.add_ball(*pos)


def test_bad_config_raises():
    with pytest.raises(ValueError, match="tool_length_m"):
        ArenaConfig(tool_length_m=-1.0)
    with pytest.raises(ValueError, match="balls"):
        ArenaConfig(balls=0)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("arena")
    return run_arena(ArenaConfig(balls=3), 0, out), out


def test_arena_run_catches_balls_and_writes_files(short_run):
    s, out = short_run
    assert s["balls_caught"] == 3
    saved = json.loads((out / "summary.json").read_text())
    assert saved["kind"] == "arena"
    for key in ("balls", "balls_caught", "trials", "v_th_final"):
        assert key in saved
    for name in ("events.csv", "trajectory.png", "fig7.png", "eb_raster.png"):
        assert (out / name).stat().st_size > 0


def test_robot_searches_for_balls_out_of_view(short_run):
    s, _ = short_run
    events = [e for e in s.events if e["run"] == "learning"]
    assert any(e["event"] == "search" for e in events)


def test_fig7_no_fired_not_taken_after_learning(short_run):
    s, _ = short_run
    assert s["fig7"]["fig7_learning"]["fired_not_taken"] > 0
    assert s["fig7"]["fig7_after"]["fired_not_taken"] == 0
    assert s["fig7"]["fig7_after"]["caught"] == 3
    # The frozen run labels its decisions with their Outcome, as the learning run does:
    # its three catches appear as correct attempts, so a "fired and not taken" would appear too.
    after = [e for e in s.events if e["run"] == "fig7_after"]
    assert sum(e.get("outcome") == "correct_attempt" for e in after) == 3


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_ten_of_ten_balls_in_seeds_0_to_4(seed):
    s = run_arena(ArenaConfig(fig7=False), seed, figures=False)
    assert s["balls_caught"] == 10
    assert np.isfinite(s["v_th_final"])
