"""The widgets (cx_bodysize.widgets, robot_bridge.widgets), driven headless through their
callbacks: the PB explorer decodes Eq. 1 as beta moves and obeys its N, gain and weight
sliders; a higher V_th fires for fewer distances; the trial player's frames are the env's
steps; bad slider values are refused with the slider's name."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("ipywidgets")

from cx_bodysize.geometry import parallax_ratio  # noqa: E402
from cx_bodysize.widgets import decision_explorer, import_ipywidgets, pb_explorer  # noqa: E402

ALPHA_DEG = 40.0


def _beta_deg(k: float, alpha_deg: float = ALPHA_DEG) -> float:
    """The beta (deg) at which Eq. 1 gives k for alpha."""
    a = math.radians(alpha_deg)
    return math.degrees(a + math.asin(math.sin(a) / k))


@pytest.fixture(scope="module")
def pb():
    return pb_explorer(alpha_deg=ALPHA_DEG, beta_deg=_beta_deg(1.5), n=30)


@pytest.fixture(scope="module")
def dec():
    return decision_explorer(n_k=16, alpha_deg=45.0)


def _defaults(pb) -> None:
    pb.update(n=30, gain_offset=1.0, gain_step=0.05, w_exc=2.0, w_inh=-1.0, alpha_deg=ALPHA_DEG)


# -- the PB ---------------------------------------------------------------------------------
def test_moving_beta_decodes_eq1_within_the_networks_resolution(pb):
    _defaults(pb)
    step = pb.networks[next(reversed(pb.networks))].params.gain_step
    decoded = []
    for k in (1.2, 1.6, 2.1, 2.35):
        beta = _beta_deg(k)
        est = pb.update(beta_deg=beta)
        assert est.k_eq1 == pytest.approx(
            parallax_ratio(math.radians(ALPHA_DEG), math.radians(beta))
        )
        assert est.k == pytest.approx(k, abs=step), f"k = {k}: decoded {est.k}"
        assert pb.values()["beta_deg"] == pytest.approx(beta)
        # What is drawn is this estimate: the current point, and layer 2's winner.
        now = [ln for ln in pb.axes["k"].get_lines() if ln.get_label() == "now"]
        assert now and now[0].get_xydata().tolist() == [[est.k_eq1, est.k]]
        layer2 = pb.axes["layer2"].collections[0].get_offsets()
        assert est.winner in layer2[:, 1]
        assert pb.result is est and pb.image.value[:8] == b"\x89PNG\r\n\x1a\n"
        decoded.append(est.k)
    assert np.all(np.diff(decoded) > 0), decoded


def test_the_gain_sliders_set_the_range_of_eq2(pb):
    _defaults(pb)
    beta = _beta_deg(1.3)
    assert math.isfinite(pb.update(beta_deg=beta).k)
    assert not pb.update(gain_offset=1.5).in_range  # G_1 = 1.5 > k: below the range
    far = _beta_deg(3.0)
    assert not pb.update(gain_offset=1.0, beta_deg=far).in_range  # G_30 = 2.45 < 3
    est = pb.update(gain_step=0.1)  # G_30 = 3.9
    assert est.k == pytest.approx(3.0, abs=0.1)
    # Layer 1 fires from the boundary up: the neurons whose gain G_i exceeds k.
    fired = np.unique(est.layer1_spikes[0])
    gains = 1.0 + 0.1 * np.arange(30)
    assert fired.min() == pytest.approx(np.searchsorted(gains, 3.0), abs=1)


def test_the_n_and_weight_sliders_build_the_network_they_show(pb):
    _defaults(pb)
    beta = _beta_deg(2.2)
    assert pb.update(beta_deg=beta).in_range  # N = 30: k up to 2.45
    est = pb.update(n=20)  # k up to 1.95: no layer-1 gain reaches 2.2
    assert not est.in_range and est.layer1_spikes[0].size == 0
    est = pb.update(beta_deg=_beta_deg(1.5))
    assert est.in_range and est.layer1_spikes[0].max() == 19
    assert pb.axes["layer1"].get_ylim()[1] == 20
    pb.update(n=30, w_exc=2.5, w_inh=-1.5)
    params = next(reversed(pb.networks))
    assert (params.n, params.w_exc, params.w_inh) == (30, 2.5, -1.5)
    _defaults(pb)


def test_refused_values_name_the_slider_and_change_nothing(pb):
    _defaults(pb)
    before, values = pb.result, pb.values()
    with pytest.raises(ValueError, match=r"pb_explorer.beta_deg must be above alpha_deg"):
        pb.update(beta_deg=ALPHA_DEG - 5)
    with pytest.raises(ValueError, match=r"pb_explorer.n must be in \[3, 200\], got 2"):
        pb.update(n=2)
    with pytest.raises(TypeError, match=r"pb_explorer.n must be an integer, got 3.5"):
        pb.update(n=3.5)
    with pytest.raises(TypeError, match=r"pb_explorer.alpha_deg must be a number, got True"):
        pb.update(alpha_deg=True)
    with pytest.raises(ValueError, match=r"pb_explorer.gain_step must be in"):
        pb.update(gain_step=-0.05)
    with pytest.raises(TypeError, match=r"pb_explorer has no slider alpha \(its sliders"):
        pb.update(alpha=0.7)
    assert pb.result is before and pb.values() == values


def test_a_moved_slider_runs_the_callback_and_shows_a_refusal(pb):
    _defaults(pb)
    pb.sliders["beta_deg"].value = _beta_deg(1.8)  # as the browser moves it
    assert pb.result.k == pytest.approx(1.8, abs=0.05) and pb.status.value == ""
    pb.sliders["beta_deg"].value = ALPHA_DEG - 10  # refused: shown, not raised
    assert "beta_deg must be above alpha_deg" in pb.status.value
    assert pb.result.k == pytest.approx(1.8, abs=0.05)  # the last good estimate stays
    pb.sliders["beta_deg"].value = _beta_deg(1.4)
    assert pb.status.value == "" and pb.result.k == pytest.approx(1.4, abs=0.05)


# -- the decision neuron ----------------------------------------------------------------------
def test_raising_v_th_shrinks_the_distances_that_fire(dec):
    sets = []
    for v_th in (0.0, 1.5, 3.0, 5.5):
        batch = dec.update(v_th=v_th)
        assert batch.v_th == v_th and batch.k.shape == dec.k.shape
        fired = batch.fired
        if fired.any() and not fired.all():  # the near ones fire, the far ones not
            assert dec.k[fired].max() < dec.k[~fired].min()
        stars = dec.axes["fires"].collections[0].get_offsets()
        assert sorted(stars[:, 0]) == sorted(dec.k[fired])
        sets.append(set(dec.k[fired]))
    assert all(b <= a for a, b in zip(sets, sets[1:], strict=False))
    assert len(sets[0]) > len(sets[1]) > len(sets[2]) > len(sets[3]) == 0
    with pytest.raises(ValueError, match=r"decision_explorer.v_th must be in \[-1, 6\]"):
        dec.update(v_th=7.0)
    with pytest.raises(TypeError, match="decision_explorer.v_th must be a number"):
        dec.update(v_th="1")


def test_the_decision_explorer_does_not_move_the_models_v_th(dec):
    dec.update(v_th=2.0)
    assert dec.model.v_th == 0.0 and dec.model.trials == 0


def test_without_ipywidgets_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ipywidgets", None)
    with pytest.raises(ImportError, match=r"'widgets' extra.*cx_bodysize\[widgets\]"):
        import_ipywidgets()
    with pytest.raises(ImportError, match="widgets"):
        pb_explorer(n=10)


def test_the_brain_widgets_load_no_body():
    code = (
        "import sys, cx_bodysize.widgets\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('robot_bridge', 'pymunk')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# -- the trial player --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def catch_config():
    from cx_bodysize.validation import replace
    from robot_bridge.tasks.catch import CatchConfig

    # A large dV_th, so that four decisions hold attempts and a give-up.
    return replace(CatchConfig(balls=2, max_trials=4), {"plasticity.delta_v_th": 0.6})


@pytest.fixture(scope="module")
def player(catch_config):
    from robot_bridge.widgets import trial_player

    return trial_player(catch_config, seed=2, max_decisions=10)


def test_the_players_frames_are_the_envs_steps(player, catch_config):
    from robot_bridge.agent import BodySizeAgent
    from robot_bridge.experiments.common import new_model
    from robot_bridge.tasks.base import run_episode
    from robot_bridge.tasks.catch import CatchEnv, catch_streams

    env = CatchEnv(catch_config)
    model = new_model(catch_config, catch_streams(2)[1], "runtime")
    agent = BodySizeAgent(model, near_px=catch_config.loop.near_ball_px)
    trials = []
    run_episode(
        env,
        agent,
        seed=2,
        on_trial=lambda before, after: trials.append((before, dict(agent.record), after)),
    )
    frames = player.frames
    assert len(frames) == len(trials) == 4 and frames[-1].truncated  # max_trials ends it
    for f, (before, record, after) in zip(frames, trials, strict=True):
        assert f.distance_m == before["distance_m"] and f.ball == before["ball"]
        assert f.action == after["action_taken"]
        assert f.success == after["success"] and f.outcome == record["outcome"]
        assert f.v_th_after == pytest.approx(record["v_th"]["reach"])
    assert {f.action for f in frames} >= {0, 1}  # an approach and a reach
    # Eq. 3 from frame to frame: up by dV_th after a fired miss, else unchanged here.
    for f, nxt in zip(frames, frames[1:], strict=False):
        assert nxt.v_th_before == f.v_th_after
    for f in frames:
        rise = 0.6 if f.outcome == "incorrect_attempt" else 0.0
        assert f.v_th_after - f.v_th_before == pytest.approx(rise)


def test_the_player_shows_the_frame_of_its_slider(player):
    for i in (2, 0, 3):
        frame = player.update(frame=i)
        assert frame is player.frames[i] and player.values() == {"frame": i}
        shown = player.axes["side"].get_images()[0].get_array()
        assert np.array_equal(np.asarray(shown), frame.side_view)
        column = np.asarray(player.axes["camera"].get_images()[0].get_array())[:, 0, :]
        assert np.allclose(column, frame.camera)
        marker = [ln for ln in player.axes["v_th"].get_lines() if "this decision" in ln.get_label()]
        assert marker[0].get_xydata().tolist() == [[i, frame.v_th_before]]
        if frame.decision is not None:
            raster = player.axes["raster"].collections[0].get_offsets()
            assert len(raster) == frame.decision.estimate.layer1_spikes[0].size
    assert not np.array_equal(player.frames[0].side_view, player.frames[3].side_view)
    assert player.play.max == len(player.frames) - 1
    with pytest.raises(ValueError, match=r"trial_player.frame must be in \[0, 3\], got 4"):
        player.update(frame=4)


def test_record_catch_refuses_a_bad_length():
    from robot_bridge.widgets import record_catch

    with pytest.raises(ValueError, match=r"record_catch.max_decisions must be an integer"):
        record_catch(max_decisions=0)
