"""The opening on Hello Robot Stretch (robot_bridge.mobile_opening): the physics decides
contact of the head, the helmet and the mast; the helmet raises the clearance; k grows with
the lintel over the body's lintels inside the PB's range; the crouched neuron is refused in
one line; the env passes Gymnasium's check_env."""

from __future__ import annotations

import pytest

from cx_bodysize.pb import ParallaxParams
from cx_bodysize.validation import ParamError
from robot_bridge.bodies import BodyError, from_document, load_body
from robot_bridge.mobile_opening import (
    MobileOpeningScene,
    body_lintel_range_m,
    noise_free_k,
    true_clearance_m,
)
from robot_bridge.tasks.opening import OpeningConfig, OpeningEnv, scene_class

NAME = "hello_robot_stretch"
HEAD_TOP = load_body(NAME).params.side_head_m[3]


def _passes(h: float, helmet: float = 0.0) -> bool:
    scene = MobileOpeningScene(h, 0, start_m=0.15, head_extension_m=helmet)
    return scene.pass_through("upright")


def test_a_lintel_below_the_head_touches_and_one_above_does_not():
    assert not _passes(HEAD_TOP - 0.01) and _passes(HEAD_TOP + 0.01)
    assert not _passes(HEAD_TOP + 0.01, helmet=0.06) and _passes(HEAD_TOP + 0.07, helmet=0.06)
    assert not _passes(1.0)  # the mast, below the head


def test_the_true_clearance_is_the_head_and_the_helmet_adds_its_height():
    bare = true_clearance_m(MobileOpeningScene(1.5, 0))
    helmet = true_clearance_m(MobileOpeningScene(1.5, 0, head_extension_m=0.06))
    assert bare == pytest.approx(HEAD_TOP, abs=1e-3)
    assert helmet - bare == pytest.approx(0.06, abs=1e-3)


def test_k_grows_with_the_lintel_inside_the_pbs_range():
    lo, hi = body_lintel_range_m(NAME, (0.0, 0.06))
    assert (lo, hi) == OpeningConfig(body=NAME).lintel_range_m == (1.39, 1.60)
    pb = ParallaxParams()
    ks = [noise_free_k(NAME, lo + 0.01 * i) for i in range(round(100 * (hi - lo)) + 1)]
    assert all(b > a for a, b in zip(ks, ks[1:], strict=False))
    assert pb.k_min <= ks[0] and ks[-1] <= pb.k_max
    assert noise_free_k(NAME, lo - 0.01) < pb.k_min  # the rule: the lowest k the PB resolves


def test_stretch_has_only_the_upright_neuron():
    assert OpeningConfig(body=NAME).options == ("upright",)
    assert OpeningConfig().options == ("upright", "crouched")
    with pytest.raises(ParamError) as info:
        OpeningConfig(body=NAME, passes="upright,crouched")
    assert "\n" not in str(info.value) and "it cannot lower itself" in str(info.value)
    with pytest.raises(ValueError, match="has only the upright pass"):
        MobileOpeningScene(1.5, 0).pass_through("crouched")
    assert scene_class(OpeningConfig(body=NAME).robot_body) is MobileOpeningScene


def test_the_env_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    env = OpeningEnv(OpeningConfig(body=NAME, lintels=6, switch_helmet_at=3))
    check_env(env)
    check_env(OpeningEnv(OpeningConfig(body=NAME, lintels=6, switch_helmet_at=3), "rgb_array"))
    assert env.action_space.n == 3
    obs, info = env.reset(seed=0)
    assert obs[4] == 1.0 and 1.39 <= info["lintel_m"] <= 1.60
    for action in (1, 1, 0, 2, 1):
        obs, reward, done, _, after = env.step(action)
        assert (
            after["success"] is None if action == 0 else reward == (1 if after["success"] else -1)
        )


def test_the_env_renders_stretch_from_the_side():
    """render() draws Stretch's side view (not the catch's top view, which its opening scene
    does not have): catches a crash, or a frame with no robot, lintel or mark in it."""
    import numpy as np

    env = OpeningEnv(
        OpeningConfig(body=NAME, lintels=4, switch_helmet_at=2), render_mode="rgb_array"
    )
    env.reset(seed=0)
    env.step(1)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    red = (frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)
    grey = (np.abs(frame[..., 0].astype(int) - frame[..., 1]) < 8) & (frame[..., 0] < 160)
    assert red.any(), "the mark is not drawn"
    assert grey.sum() > 200, "the robot and the lintel are not drawn"


def test_the_side_view_is_data_and_a_body_without_one_is_refused(tmp_path):
    """Stretch's side view is its description's ``[side_view]`` (the boxes the scene builds,
    recorded in a run's description), and a wheeled body without one, or with a box turned
    inside out, is refused in one line naming it: catches figures typed in code again, or a
    body whose missing side view would build an empty robot that never touches a lintel."""
    import dataclasses

    body = load_body(NAME)
    doc = body.document()
    assert doc["side_view"]["side_head_m"] == [-0.097, 0.07, 1.27, 1.40]
    scene = MobileOpeningScene(1.5, 0)
    assert len(scene.shapes) == 4 and scene.camera_position()[1] == body.params.side_camera_m[1]
    bare = {k: v for k, v in doc.items() if k != "side_view"}
    no_view = from_document(bare)
    assert not no_view.params.has_side_view
    import tomli_w

    path = tmp_path / "stretch_without_side_view.toml"
    path.write_bytes(tomli_w.dumps(bare).encode())
    with pytest.raises(ParamError, match="needs its side view .* has none"):
        OpeningConfig(body=str(path))
    with pytest.raises(ValueError, match="needs its side view"):
        MobileOpeningScene(1.5, 0, body=no_view)
    bad = dict(doc, side_view=dict(doc["side_view"], side_mast_m=[0.1, -0.1, 0.2, 1.3]))
    with pytest.raises(BodyError, match=r"\[side_view\].*side_mast_m"):
        from_document(bad)
    part = dict(doc, side_view={k: v for k, v in doc["side_view"].items() if k != "side_lift_m"})
    with pytest.raises(BodyError, match="missing side_view.side_lift_m"):
        from_document(part)
    assert dataclasses.replace(body.params, tool_length_m=0.0) == body.params
