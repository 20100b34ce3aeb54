"""Tests of robot_bridge.camera: projection, rendering, red-blob detection."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.camera import CameraParams, Detection, PinholeCamera

R = 0.035


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    x=st.floats(0.3, 2.0),
    cam_y=st.floats(0.15, 0.45),
    pitch_off=st.floats(-0.2, 0.2),
)
def test_elevation_matches_scene_geometry(x, cam_y, pitch_off):
    cam = PinholeCamera()
    c = np.array([0.0, cam_y])
    ball = np.array([x, R])
    true = math.atan2(ball[1] - c[1], ball[0] - c[0])
    det = cam.look(c, true + pitch_off, ball, R)
    assert det.visible and not det.clipped
    # to 0.003 px (a pixel is 3.5 mrad): the edge rows' coverage is integrated numerically,
    # good to a few microradians (1.4e-6 rad seen), so 1e-6 failed on some draws
    assert det.elevation_rad == pytest.approx(true, abs=1e-5)


def test_ball_is_a_run_of_red_pixels_and_size_shrinks_with_distance():
    cam = PinholeCamera()
    sizes = []
    for x in (0.3, 0.6, 1.2):
        img = cam.render(np.array([0.0, 0.3]), math.atan2(R - 0.3, x), np.array([x, R]), R)
        red = np.flatnonzero(img[:, 0] - 0.5 * (img[:, 1] + img[:, 2]) > 0.5)
        assert red.size > 0 and np.all(np.diff(red) == 1)  # one contiguous run
        sizes.append(cam.detect(img, 0.0).size_px)
    assert sizes[0] > sizes[1] > sizes[2]
    # apparent size of a sphere: 2 f tan(asin(r / d)) at the image centre
    d = math.hypot(1.2, 0.3 - R)
    assert sizes[2] == pytest.approx(2 * cam.params.focal_px * math.tan(math.asin(R / d)), rel=0.02)


def test_sub_pixel_centroid_moves_smoothly():
    cam = PinholeCamera()
    c = np.array([0.0, 0.3])
    rows = [
        cam.look(c, -0.2, np.array([0.8 + dx, R]), R).centroid_px for dx in np.linspace(0, 0.01, 6)
    ]
    steps = np.diff(rows)
    assert np.all(steps < 0)  # farther ball -> higher in the image (smaller row)
    assert np.all(np.abs(steps) < 1.0)  # less than a pixel per 2 mm, not quantised to whole rows
    assert np.ptp(steps) < 0.2 * np.abs(steps).mean()


@pytest.mark.parametrize("pitch", [0.6, -1.5])
def test_ball_out_of_view_is_not_visible_without_error(pitch):
    cam = PinholeCamera()
    det = cam.look(np.array([0.0, 0.3]), pitch, np.array([0.5, R]), R)
    assert det == Detection.not_visible() or (not det.visible)
    assert math.isnan(det.elevation_rad)


def test_ball_behind_camera_is_not_visible():
    det = PinholeCamera().look(np.array([0.0, 0.3]), 0.0, np.array([-0.5, R]), R)
    assert not det.visible


def test_noise_is_seeded_and_has_the_requested_spread():
    c, ball = np.array([0.0, 0.3]), np.array([0.6, R])
    a = [
        PinholeCamera(centroid_noise_px=0.5, rng=7).look(c, -0.4, ball, R).centroid_px
        for _ in range(1)
    ]
    b = [
        PinholeCamera(centroid_noise_px=0.5, rng=7).look(c, -0.4, ball, R).centroid_px
        for _ in range(1)
    ]
    assert a == b
    cam = PinholeCamera(centroid_noise_px=0.5, rng=1)
    exact = PinholeCamera().look(c, -0.4, ball, R).centroid_px
    rows = np.array([cam.look(c, -0.4, ball, R).centroid_px for _ in range(400)])
    assert np.std(rows - exact) == pytest.approx(0.5, rel=0.15)


def test_resolution_and_field_of_view_defaults_follow_the_robot():
    p = CameraParams()
    assert (p.width_px, p.height_px, p.hfov_deg, p.vfov_deg) == (320, 240, 58.0, 46.0)
    cam = PinholeCamera(p)
    # the top and bottom image edges are +-23 deg off the axis
    assert math.degrees(float(cam.row_to_angle(0.0))) == pytest.approx(23.0)
    assert math.degrees(float(cam.row_to_angle(240.0))) == pytest.approx(-23.0)


@pytest.mark.parametrize(
    "field, value", [("height_px", 0), ("width_px", -3), ("vfov_deg", 0.0), ("hfov_deg", 200.0)]
)
def test_bad_camera_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        CameraParams(**{field: value})


def test_negative_noise_is_rejected():
    with pytest.raises(ValueError, match="centroid_noise_px"):
        PinholeCamera(centroid_noise_px=-1.0)


# -- pixel quantisation (CameraParams.quantise) ------------------------------------------------
QUANTISED = CameraParams(quantise=True)


def _on_axis(distance_m, psi):
    return distance_m * np.array([math.cos(psi), math.sin(psi)])


@pytest.mark.parametrize("distance_m", [8.0, 12.0])
def test_a_quantised_tiny_disc_has_a_half_pixel_centroid_and_a_whole_pixel_size(distance_m):
    """A disc of 1-3 px lights two columns of the same rows (it is centred on the principal
    point), so the lit pixels' centroid is a row centre or half-way between two, and the
    size a whole number of rows. Catches a detector that still reads sub-pixel coverage."""
    cam = PinholeCamera(QUANTISED)
    centres = set()
    for psi in np.linspace(-0.01, 0.01, 41):  # sub-pixel phases over about 6 px
        det = cam.look(np.zeros(2), 0.0, _on_axis(distance_m, psi), R)
        assert det.visible
        assert (2 * det.centroid_px) % 1 == 0, det.centroid_px
        assert det.size_px == int(det.size_px) >= 1
        centres.add(det.centroid_px)
    ideal = PinholeCamera().look(np.zeros(2), 0.0, _on_axis(distance_m, 0.004), R)
    assert ideal.centroid_px % 0.5 != 0  # the ideal detector is sub-pixel there
    assert len(centres) < 41  # the phases collapse onto the grid


def test_quantisation_converges_to_the_unquantised_detection_for_a_large_disc():
    """The lit pixels' centroid and size approach the ideal detector's as the disc grows:
    on the axis within 0.12 px and one row; off the axis the centroid approaches the centre
    of the ball's elliptical image (the midpoint of its edges; the area centroid a blob
    detector reports, whose perspective bias the ideal detector's edge-ray bisector has
    not). Catches a rasteriser off by a pixel or half a pixel."""
    quantised, ideal = PinholeCamera(QUANTISED), PinholeCamera()
    worst = {}
    for distance_m in (0.25, 3.0):
        on_axis, off_axis, size = [], [], []
        for psi in np.linspace(-0.003, 0.003, 13):
            q = quantised.look(np.zeros(2), 0.0, _on_axis(distance_m, psi), R)
            u = ideal.look(np.zeros(2), 0.0, _on_axis(distance_m, psi), R)
            on_axis.append(abs(q.centroid_px - u.centroid_px))
            size.append(abs(q.size_px - u.size_px) / u.size_px)
        for psi in np.linspace(-0.2, 0.2, 21):
            q = quantised.look(np.zeros(2), 0.0, _on_axis(distance_m, psi), R)
            half = math.asin(R / distance_m)
            middle = 0.5 * (quantised.angle_to_row(psi + half) + quantised.angle_to_row(psi - half))
            off_axis.append(abs(q.centroid_px - middle))
        worst[distance_m] = (max(on_axis), max(off_axis), max(size))
    big, small = worst[0.25], worst[3.0]
    assert big[0] < 0.12 and big[1] < 0.12 and big[2] < 1 / 80  # an 83 px disc
    assert small[2] > 5 * big[2]  # a 7 px disc: its size is off by up to a row in 7


def test_quantisation_is_off_by_default_and_set_by_a_body_description(tmp_path):
    """The shipped bodies keep the ideal detector (the committed results are of it); a
    description with ``[camera] quantise = true`` gives a scene, and a catch config, whose
    camera quantises. Catches a loader that drops the field."""
    import tomli_w

    from robot_bridge.bodies import load_body
    from robot_bridge.scene import CatchScene
    from robot_bridge.tasks.catch import CatchConfig

    assert not load_body("darwin_op2").camera.quantise
    assert not load_body("robotis_op3").camera.quantise
    doc = load_body("darwin_op2").document()
    doc["camera"]["quantise"] = True
    path = tmp_path / "quantised.toml"
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    assert load_body(path).camera == dataclasses.replace(
        load_body("darwin_op2").camera, quantise=True
    )
    config = CatchConfig(body=str(path), centroid_noise_px=0.0)
    scene = CatchScene.from_config(config, 0.5, seed=0)
    assert scene.camera.params.quantise
    scene.stand()
    det = scene.detect()
    assert det.visible and det.size_px == int(det.size_px)
    ideal = CatchScene(0.0, 0.5, seed=0).detect()
    assert ideal.size_px != int(ideal.size_px)


def test_the_camera_section_quotes_the_bodys_camera():
    """docs/robot.md's camera section types the resolution, field of view and focal length;
    they are the default body's camera (a changed camera the page still quotes fails)."""
    from pathlib import Path

    from robot_bridge.bodies import default_body

    c = default_body().camera
    page = (Path(__file__).resolve().parents[1] / "docs" / "robot.md").read_text(encoding="utf-8")
    page = " ".join(page.split())
    cy = c.height_px / 2
    for quoted in (
        f"Pinhole, {c.width_px} x {c.height_px} px, {c.hfov_deg:g} x {c.vfov_deg:g} degrees",
        f"one column of {c.height_px} px, focal length f = {cy:g} / tan({c.vfov_deg / 2:g} deg) = "
        f"{c.focal_px:.1f} px",
        f"`{cy:g} - f tan(psi)`",
    ):
        assert quoted in page, f"docs/robot.md does not say {quoted!r}"


@pytest.mark.parametrize("body", ["darwin_op2", "robotis_op3", "hello_robot_stretch"])
def test_the_compiled_rasteriser_counts_as_numpy_does(body, monkeypatch):
    """The quantised camera's rows in C (``cx_lit_rows`` of the robot's stepper library) give
    the counts numpy gives, bit for bit, on every body's camera: balls near and far, at the
    image's edges, partly out of it, behind the camera and around it. Catches a clip bound
    or an operation changed (a count off at a chord's end); a reordering that moves a value
    by an ulp shows only where a chord's end falls on a pixel's centre, which whole runs
    compared file for file cover (tests/test_stepper.py, the reproduce checks)."""
    from robot_bridge import camera as camera_module
    from robot_bridge import stepper
    from robot_bridge.bodies import load_body

    if stepper.library() is None:
        pytest.skip("no C compiler: the camera counts in numpy")
    params = dataclasses.replace(load_body(body).camera, quantise=True)
    cam = PinholeCamera(params, 0.0, np.random.default_rng(0))
    rng = np.random.default_rng(7)
    cases = []
    for _ in range(600):
        cam_xy = rng.uniform(-0.2, 0.2, 2)
        pitch = rng.uniform(-4.0, 4.0)  # any direction, unwrapped
        angle = pitch + rng.normal(0.0, math.radians(params.vfov_deg) / 1.5)
        d = float(np.exp(rng.uniform(np.log(0.02), np.log(4.0))))
        ball = cam_xy + d * np.array([math.cos(angle), math.sin(angle)])
        cases.append((cam_xy, pitch, ball, float(rng.choice([0.012, 0.035, 0.2]))))
    assert camera_module._compiled_lit_rows() is not None
    compiled = [cam._lit_columns(*c) for c in cases]
    monkeypatch.setattr(camera_module, "_compiled_lit_rows", lambda: None)
    lit = 0
    for c, got in zip(cases, compiled, strict=True):
        want = cam._lit_columns(*c)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        lit += bool(want[0].any())
    assert 100 < lit < 600  # lit balls and unlit ones are both compared
