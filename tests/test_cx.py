"""CentralComplex composes the PB, FB and EB; reset() resets every part."""

import math

import pytest

from cx_bodysize.cx import CentralComplex
from cx_bodysize.eb import EllipsoidBody
from cx_bodysize.fb import FanShapedBody
from cx_bodysize.model import BodySizeModel


@pytest.fixture(scope="module")
def cx():
    return CentralComplex(BodySizeModel(seed=0), FanShapedBody(seed=0), EllipsoidBody(seed=0))


def test_seen_target_is_remembered_and_steered_to(cx):
    cx.reset()
    cx.see(math.radians(60))
    assert cx.steer().turn_steps > 0  # target to the left: turn left
    cx.turned(math.radians(60))  # the robot turned towards it
    assert abs(math.degrees(cx.remembered_bearing)) < 15
    assert cx.steer().turn_steps == 0


def test_reset_resets_every_part(cx):
    cx.see(0.5)
    cx.pb.v_th = 2.0
    cx.fb.weights[:] = (1.0, 0.0)
    cx.reset()
    assert math.isnan(cx.remembered_bearing)
    assert cx.steer() is None
    assert cx.v_th == 0.0
    assert cx.fb.weights[0] == cx.fb.weights[1]


def test_decisions_go_through_the_pb(cx):
    d = cx.decide(math.radians(40), math.radians(52))
    before = cx.v_th
    cx.learn(d, success=False)  # fired and not taken: V_th rises (Eq. 3)
    assert d.fired and cx.v_th > before


def test_wrong_parts_raise():
    with pytest.raises(ValueError, match="pb"):
        CentralComplex(object(), FanShapedBody(seed=0), EllipsoidBody(seed=0))
