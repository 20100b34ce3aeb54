import pytest

from cx_bodysize.plasticity import Outcome, PlasticityParams, classify, update_threshold

P = PlasticityParams(delta_v_th=0.1)


def test_eq3_failed_attempt_raises_threshold():
    out = classify(fired=True, attempted=True, success=False)
    assert out is Outcome.INCORRECT_ATTEMPT
    assert update_threshold(1.0, out, P) == pytest.approx(1.1)


def test_eq3_successful_exploration_lowers_threshold():
    out = classify(fired=False, attempted=True, success=True)
    assert out is Outcome.INCORRECT_GIVE_UP
    assert update_threshold(1.0, out, P) == pytest.approx(0.9)


@pytest.mark.parametrize(
    "fired, attempted, success, expected",
    [
        (True, True, True, Outcome.CORRECT_ATTEMPT),
        (False, True, False, Outcome.CORRECT_GIVE_UP),
        (False, False, None, Outcome.UNTESTED_GIVE_UP),
    ],
)
def test_eq3_correct_predictions_leave_threshold(fired, attempted, success, expected):
    out = classify(fired, attempted, success)
    assert out is expected
    assert update_threshold(1.3, out, P) == 1.3


def test_inconsistent_trials_are_rejected():
    with pytest.raises(ValueError, match="fired decision"):
        classify(True, False, None)
    with pytest.raises(ValueError, match="success"):
        classify(False, True, None)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"delta_v_th": 0.0}, "delta_v_th"),
        ({"explore_prob": 1.5}, "explore_prob"),
        ({"v_th_init": float("inf")}, "v_th_init"),
    ],
)
def test_bad_params(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlasticityParams(**kwargs)
