"""The robot's compiled physics steps (robot_bridge.stepper): the same state as the Python
loop, bit for bit, and the Python loop wherever they cannot be had."""

from __future__ import annotations

import numpy as np
import pytest

from robot_bridge import behaviours, stepper
from robot_bridge.scene import CatchScene
from robot_bridge.stride import GapScene, stride

needs_stepper = pytest.mark.skipif(stepper.library() is None, reason="no C compiler")


def _state(scene) -> list[tuple]:
    bodies = list(scene.robot.bodies.values()) + [scene.world.ball]
    return [(tuple(b.position), b.angle, tuple(b.velocity), b.angular_velocity) for b in bodies] + [
        (scene.time_s,),
        tuple(s.target for s in scene.robot.servos.values()),
    ]


def _reach_and_walk(scene) -> None:
    behaviours.crouch(scene)
    behaviours.reach(scene)
    behaviours.approach(scene, 2)
    scene.step(50)


@needs_stepper
def test_a_scene_steps_to_the_same_state_compiled_and_in_python(monkeypatch):
    states = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", flag)
        scene = CatchScene(ball_distance_m=0.3, seed=201, tool_length_m=0.12)
        _reach_and_walk(scene)
        states[flag] = _state(scene)
        assert (scene._stepper is not None and scene._stepper._library) or flag == "0"
    assert states["1"] == states["0"]


@needs_stepper
def test_a_stride_over_a_gap_is_the_same_compiled_and_in_python(monkeypatch):
    out = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", flag)
        scene = GapScene(gap_m=0.10, seed=202)
        landed = stride(scene)
        out[flag] = (landed, _state(scene))
    assert out["1"] == out["0"]


@needs_stepper
def test_observers_see_every_step_and_the_same_state(monkeypatch):
    monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", "1")
    seen = []
    watched = CatchScene(ball_distance_m=0.3, seed=203)
    watched.observe(lambda s: seen.append(s.time_s))
    plain = CatchScene(ball_distance_m=0.3, seed=203)
    before = watched._steps_taken
    for scene in (watched, plain):
        behaviours.crouch(scene)
    assert len(seen) == watched._steps_taken - before > 100
    assert np.allclose(np.diff(seen), watched.dt_s)
    # Bodies and targets alike; the clock is summed step by step when observed and n steps
    # at a time otherwise (the last bit of ``time_s`` may differ: it always could).
    assert _state(watched)[:-2] == _state(plain)[:-2]
    assert _state(watched)[-1] == _state(plain)[-1]


@needs_stepper
def test_a_servo_changed_after_the_stepper_was_made_is_stepped_in_python(monkeypatch):
    states = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", flag)
        scene = CatchScene(ball_distance_m=0.3, seed=204)  # its stepper made (flag 1)
        scene.robot.servos["knee"].gain *= 0.5
        behaviours.crouch(scene)
        states[flag] = _state(scene)
    assert states["1"] == states["0"]


def test_without_a_compiler_the_scene_steps_in_python(monkeypatch, tmp_path):
    monkeypatch.setenv("CX_BODYSIZE_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(stepper.shutil, "which", lambda name: None)
    stepper._load.cache_clear()
    try:
        assert stepper.library() is None
        scene = CatchScene(ball_distance_m=0.3, seed=205)
        behaviours.crouch(scene)
        assert scene._stepper is not None and scene._stepper._library is False
        assert np.isfinite(scene.robot.bodies["torso"].angle)
    finally:
        stepper._load.cache_clear()


def test_step_targets_checks_its_shape():
    scene = CatchScene(ball_distance_m=0.3, seed=206)
    with pytest.raises(ValueError, match=r"targets must have shape \(steps, 6\), got \(3, 5\)"):
        scene.step_targets(np.zeros((3, 5)))


@needs_stepper
def test_motor_programs_computed_at_once_set_the_targets_of_step_by_step(monkeypatch):
    """`kinematics.tip_path_targets` and the compiled walk against the per-step loops they
    replace (each posture set through `DarwinOP.set_targets`, each step a `translate` and a
    `step(1)`): the same state bit for bit."""
    monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", "1")
    states = {}
    for at_once in (True, False):
        if not at_once:
            monkeypatch.setattr(behaviours, "_plain_targets", lambda scene: False)
            monkeypatch.setattr(CatchScene, "walk_steps", property(lambda self: None))
        scene = CatchScene(ball_distance_m=0.25, seed=205, tool_length_m=0.12)
        _reach_and_walk(scene)
        states[at_once] = _state(scene)
    assert states[True] == states[False]


def _arm_state(scene) -> list[tuple]:
    bodies = (scene.arm, scene.world.ball)
    return [(tuple(b.position), b.angle, tuple(b.velocity), b.angular_velocity) for b in bodies] + [
        (scene.time_s, scene.extension_m, tuple(scene.pose), scene.pan_rad)
    ]


def _arm_runs(monkeypatch, run) -> dict:
    """``run(scene)`` on a fresh Stretch scene with the compiled steps on and off: each
    state after it, and the steps taken in C with them on (the C loop must have run)."""
    from robot_bridge.mobile import DriveByScene

    compiled = []
    extend = stepper.ArmStepper.extend

    def counted(self, *args):
        done = extend(self, *args)
        compiled.append(0 if done is None else done[0])
        return done

    monkeypatch.setattr(stepper.ArmStepper, "extend", counted)
    states = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("CX_BODYSIZE_FAST_STEP", flag)
        compiled.clear()
        scene = DriveByScene(0.12, 0.35, seed=207)
        states[flag] = (run(scene), _arm_state(scene))
        states[f"{flag} in C"] = sum(compiled)
    assert states["0 in C"] == 0
    return states


@needs_stepper
def test_a_wheeled_body_s_arm_telescopes_to_the_same_state_compiled_and_in_python(monkeypatch):
    """`DriveByScene._extend` in C (`cx_extend`) against its Python loop: catch attempts
    whose reaches push the ball, a sidestep and the arm's own reach test (the ball abeam of
    the gripper, pushed along the arm), the same state bit for bit."""

    def run(scene):
        outcomes, moved = [], []
        for _ in range(3):
            scene.acquire_parallax()
            start = scene.world.ball_position()
            outcomes.append(scene.attempt_catch())
            moved.append(float(np.linalg.norm(scene.world.ball_position() - start)))
            scene.approach(1)
        p = scene.params
        ball = scene.world.ball
        ball.position = tuple(scene._to_world(p.arm_x_m, p.tip_retracted_y_m - 0.3))
        scene.space.reindex_shapes_for_body(ball)
        start = scene.world.ball_position()
        scene.reach()
        moved.append(float(np.linalg.norm(scene.world.ball_position() - start)))
        return outcomes, moved

    states = _arm_runs(monkeypatch, run)
    outcomes, moved = states["1"][0]
    assert moved[-1] > 0.05 and any(m > 1e-3 for m in moved[:-1])  # the arm hit the ball
    assert states["1 in C"] > 10000  # (a reach is 5200 steps of 2 ms)
    assert states["1"] == states["0"]


@needs_stepper
def test_a_wheeled_body_s_arm_stops_at_its_step_limit_compiled_and_in_python(monkeypatch):
    """The arm's loop is bounded (`mobile._arm_step_limit`): past it, C and Python alike
    stop after the same steps and say so in one line."""
    from robot_bridge import mobile

    assert mobile._arm_step_limit(0.52, 0.1 * 0.002) == 2600 + 2
    with pytest.raises(ValueError, match="the arm's step must be a finite distance > 0"):
        mobile._arm_step_limit(0.52, 0.0)
    monkeypatch.setattr(mobile, "_arm_step_limit", lambda distance, step: 25)

    def run(scene):
        with pytest.raises(RuntimeError, match=r"did not get from 0\.0 m to .* in 25 steps") as e:
            scene.reach()
        return str(e.value)

    states = _arm_runs(monkeypatch, run)
    assert states["1 in C"] == 24  # the first step in Python (pymunk checks new bodies)
    assert states["1"] == states["0"]
    clock = 0.0
    for _ in range(25):
        clock += 0.002
    time_s, extension_m = states["1"][1][-1][:2]
    assert time_s == clock and 0 < extension_m < 0.52
