"""Reactive controller: turns away from the nearer side, limits, speeds."""

from __future__ import annotations

import pytest

from focalnav.control.reactive import (
    DEFAULT,
    ReactiveConfig,
    car_speed_profile,
    car_steer,
    rover_twist,
    turn_terms,
)
from focalnav.core.errors import InputError

FAR = 0.8


def test_open_space_goes_straight() -> None:
    assert car_steer((FAR, FAR, FAR)) == 0.0
    v, w = rover_twist((FAR, FAR, FAR))
    assert v == pytest.approx(DEFAULT.rover_v_max) and w == 0.0


def test_obstacle_left_turns_right_and_right_turns_left() -> None:
    assert car_steer((0.3, FAR, FAR)) < 0
    assert car_steer((FAR, FAR, 0.3)) > 0
    assert rover_twist((0.3, FAR, FAR))[1] < 0
    assert rover_twist((FAR, FAR, 0.3))[1] > 0


def test_proportional_and_clipped() -> None:
    assert abs(car_steer((0.6, FAR, FAR))) < abs(car_steer((0.5, FAR, FAR)))
    assert car_steer((0.1, 0.1, FAR)) == pytest.approx(-DEFAULT.max_steer)
    assert abs(rover_twist((0.1, 0.1, FAR))[1]) <= DEFAULT.max_omega


def test_centre_obstacle_turns_to_the_open_side_and_slows_rover() -> None:
    assert car_steer((0.75, 0.3, 0.6)) > 0  # left more open
    assert car_steer((0.6, 0.3, 0.75)) < 0
    assert turn_terms((FAR, 0.3, FAR))[1] > 0  # tie -> left
    v, _ = rover_twist((FAR, 0.2, FAR))
    assert v == pytest.approx(DEFAULT.rover_v_min)


def test_speed_profile_and_validation() -> None:
    assert car_speed_profile(0.0) == pytest.approx(1.9)
    assert car_speed_profile(100.0) == pytest.approx(0.9)
    assert 0.9 < car_speed_profile(1.5) < 1.9
    with pytest.raises(InputError):
        car_steer((0.5, 0.5))
    with pytest.raises(InputError, match="stop_m"):
        ReactiveConfig(stop_m=0.9)
    with pytest.raises(InputError, match="react_m"):
        ReactiveConfig(react_m=-1.0)


# --------------------------------------------------------------------------- optic-flow balance
def test_flow_balance_turns_away_from_the_larger_flow() -> None:
    from focalnav.control.reactive import FLOW_DEFAULT, flow_car_steer, flow_rover_twist, flow_turn

    balance, front = flow_turn([2.0, 0.0, 1.0])
    assert balance == pytest.approx((1.0 - 2.0) / 3.0) and front == 0.0  # left nearer: turn right
    assert flow_car_steer([2.0, 0.0, 1.0]) < 0 < flow_car_steer([1.0, 0.0, 2.0])
    assert flow_turn([0.01, 0.0, 0.02]) == (0.0, 0.0)  # below min_nearness: no balance term
    # time to contact 0.4 s < 0.8 s: half-strength front term towards the side with less flow
    _, front = flow_turn([1.0, 2.5, 3.0])
    assert front == pytest.approx(1.0 - 0.4 / FLOW_DEFAULT.tau_react_s)
    assert flow_turn([3.0, 2.5, 1.0])[1] == pytest.approx(-front)
    v, w = flow_rover_twist([1.0, 2.5, 3.0])
    assert w > 0 and 0.64 <= v < 0.74
    v, w = flow_rover_twist([1.0, 0.0, 1.0])
    assert (v, w) == (pytest.approx(0.74), 0.0)


def test_flow_balance_bad_input() -> None:
    from focalnav.control.reactive import FlowBalanceConfig, flow_turn

    with pytest.raises(InputError):
        flow_turn([1.0, float("nan"), 1.0])
    with pytest.raises(InputError):
        flow_turn([1.0, 1.0])
    with pytest.raises(InputError, match="tau_react_s"):
        FlowBalanceConfig(tau_react_s=-1.0)
