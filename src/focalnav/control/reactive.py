"""State-less reactive obstacle avoidance from three proximity readings (proximity paper IV-B).

The three readings are distances (m) from sensors (or networks imitating them) pointing left
(+30 deg), ahead (0 deg) and right (-30 deg). The controller has no memory: thresholds decide
whether to react, and the reaction is proportional to how far a reading is inside the threshold.

- Side term: ``push = max(0, react - left) - max(0, react - right)`` (m); positive means the
  left side is nearer, so the vehicle turns right (negative steer / yaw rate).
- Centre term: when ``centre < react``, turn by ``k_centre * (react - centre)`` towards the
  side with the larger reading (left on a tie).

RC car (:func:`car_steer`): steering angle (rad, + left) clipped to ``max_steer``; the throttle is
not the controller's: it follows :func:`car_speed_profile`, a stand-in for the paper's manual
throttle (about 0.9-1.9 m/s). Rover (:func:`rover_twist`): yaw rate (rad/s) from the same terms,
and forward speed from ``v_max`` down to ``v_min`` as the centre reading falls from ``react`` to
``stop`` (the paper's rover drove 0.64-0.74 m/s).

The paper gives no gains; the defaults below are ours (tuned by hand in simulation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.errors import InputError


@dataclass(frozen=True)
class ReactiveConfig:
    """Gains and thresholds of the reactive controller.

    Attributes
    ----------
    react_m : float, m, readings below this trigger a reaction (IR valid range is 0.1-0.8 m)
    stop_m : float, m, rover centre reading at which it is down to ``rover_v_min``
    k_side_steer : float, rad/m, car steering per metre of side push
    k_centre_steer : float, rad/m, car steering per metre of centre intrusion
    max_steer : float, rad, car steering limit (the RC car's servo: 0.44 rad)
    k_side_omega : float, (rad/s)/m, rover yaw rate per metre of side push
    k_centre_omega : float, (rad/s)/m, rover yaw rate per metre of centre intrusion
    max_omega : float, rad/s, rover yaw-rate limit
    rover_v_max, rover_v_min : float, m/s, rover forward speed in the open / near an obstacle
    car_v_start, car_v_end : float, m/s, the car's manual throttle profile: from ``car_v_start``
        at t = 0 linearly to ``car_v_end`` at ``car_ramp_s`` and held there
    car_ramp_s : float, s
    """

    react_m: float = 0.7
    stop_m: float = 0.25
    k_side_steer: float = 2.0
    k_centre_steer: float = 2.5
    max_steer: float = 0.44
    k_side_omega: float = 6.0
    k_centre_omega: float = 8.0
    max_omega: float = 3.0
    rover_v_max: float = 0.74
    rover_v_min: float = 0.64
    car_v_start: float = 1.9
    car_v_end: float = 0.9
    car_ramp_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("react_m", "stop_m", "max_steer", "max_omega", "rover_v_max", "rover_v_min",
                     "car_v_start", "car_v_end", "car_ramp_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"ReactiveConfig.{name} must be a positive number, got {v!r}")
        for name in ("k_side_steer", "k_centre_steer", "k_side_omega", "k_centre_omega"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"ReactiveConfig.{name} must be >= 0, got {v!r}")
        if not self.stop_m < self.react_m:
            raise InputError("ReactiveConfig.stop_m must be below react_m")
        if not self.rover_v_min <= self.rover_v_max:
            raise InputError("ReactiveConfig.rover_v_min must not exceed rover_v_max")


DEFAULT = ReactiveConfig()


def _check(readings) -> tuple[float, float, float]:
    r = np.asarray(readings, dtype=float)
    if r.shape != (3,) or not np.all(np.isfinite(r)):
        raise InputError(f"readings must be 3 finite distances (left, centre, right) in m, got {readings!r}")
    return float(r[0]), float(r[1]), float(r[2])


def turn_terms(readings, config: ReactiveConfig = DEFAULT) -> tuple[float, float]:
    """(side, centre) turn terms (m, + turn left) of ``readings`` (left, centre, right; m)."""
    left, centre, right = _check(readings)
    react = config.react_m
    side = -(max(0.0, react - left) - max(0.0, react - right))
    intrusion = max(0.0, react - centre)
    centre_term = intrusion if left >= right else -intrusion
    return side, centre_term


def car_steer(readings, config: ReactiveConfig = DEFAULT) -> float:
    """Steering angle (rad, + left, within +-max_steer) for readings (left, centre, right; m)."""
    side, centre = turn_terms(readings, config)
    steer = config.k_side_steer * side + config.k_centre_steer * centre
    return float(np.clip(steer, -config.max_steer, config.max_steer))


def car_speed_profile(t: float, config: ReactiveConfig = DEFAULT) -> float:
    """The car's manual throttle (m/s) at time ``t`` (s): linear from car_v_start to car_v_end."""
    a = float(np.clip(t / config.car_ramp_s, 0.0, 1.0))
    return float(config.car_v_start + a * (config.car_v_end - config.car_v_start))


def rover_twist(readings, config: ReactiveConfig = DEFAULT) -> tuple[float, float]:
    """(v m/s, omega rad/s + left) for the rover from readings (left, centre, right; m)."""
    side, centre = turn_terms(readings, config)
    omega = float(np.clip(config.k_side_omega * side + config.k_centre_omega * centre,
                          -config.max_omega, config.max_omega))
    c = _check(readings)[1]
    a = float(np.clip((c - config.stop_m) / (config.react_m - config.stop_m), 0.0, 1.0))
    v = config.rover_v_min + a * (config.rover_v_max - config.rover_v_min)
    return float(v), omega


# --------------------------------------------------------------------------- optic-flow balance
@dataclass(frozen=True)
class FlowBalanceConfig:
    """Gains of the optic-flow balance controller (a baseline; the gains are ours).

    The controller steers away from the side whose translational optic flow is larger (the
    "centring" response of insects and of Srinivasan-style corridor robots) and turns harder
    when the expansion ahead says the time to contact is short.

    Attributes
    ----------
    k_balance_steer : float, rad, car steering per unit of imbalance (nl - nr) / (nl + nr)
    k_balance_omega : float, rad/s, rover yaw rate per unit of imbalance
    tau_react_s : float, s, time to contact below which the frontal term acts
    k_front_steer : float, rad, car steering at zero time to contact (linear in tau)
    k_front_omega : float, rad/s, rover yaw rate at zero time to contact
    min_nearness : float, 1/s, below this summed side nearness the balance term is off (no flow)
    """

    k_balance_steer: float = 0.5
    k_balance_omega: float = 2.0
    tau_react_s: float = 0.8
    k_front_steer: float = 0.44
    k_front_omega: float = 3.0
    min_nearness: float = 0.05

    def __post_init__(self) -> None:
        for f in ("k_balance_steer", "k_balance_omega", "tau_react_s", "k_front_steer", "k_front_omega",
                  "min_nearness"):
            v = getattr(self, f)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"FlowBalanceConfig.{f} must be a finite number >= 0, got {v!r}")


FLOW_DEFAULT = FlowBalanceConfig()


def flow_turn(nearness, config: FlowBalanceConfig = FLOW_DEFAULT) -> tuple[float, float]:
    """(balance, front) turn terms (+ turn left, both in [-1, 1]) from translational optic-flow
    nearness (left, centre, right; 1/s, i.e. speed / distance: larger is nearer).

    balance = (nr - nl) / (nl + nr) (turn away from the nearer side); front = +-(1 - tau /
    tau_react) when the centre's time to contact tau = 1 / nc is below ``tau_react_s``, towards
    the side with less flow.
    """
    n = np.asarray(nearness, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)):
        raise InputError(f"nearness must be 3 finite values (left, centre, right) in 1/s, got {nearness!r}")
    nl, nc, nr = (max(0.0, float(v)) for v in n)
    total = nl + nr
    balance = (nr - nl) / total if total > config.min_nearness else 0.0
    front = 0.0
    if nc > 0 and 1.0 / nc < config.tau_react_s:
        front = 1.0 - (1.0 / nc) / config.tau_react_s
        front = front if nl <= nr else -front
    return balance, front


def flow_car_steer(nearness, config: FlowBalanceConfig = FLOW_DEFAULT, *, max_steer: float = DEFAULT.max_steer) -> float:
    """Car steering angle (rad, + left, within +-max_steer) from flow nearness (left, centre, right)."""
    balance, front = flow_turn(nearness, config)
    return float(np.clip(config.k_balance_steer * balance + config.k_front_steer * front, -max_steer, max_steer))


def flow_rover_twist(nearness, config: FlowBalanceConfig = FLOW_DEFAULT, *,
                     reactive: ReactiveConfig = DEFAULT) -> tuple[float, float]:
    """(v m/s, omega rad/s + left) for the rover from flow nearness: yaw rate from the balance
    and front terms, speed from rover_v_max down to rover_v_min as the front term grows."""
    balance, front = flow_turn(nearness, config)
    omega = float(np.clip(config.k_balance_omega * balance + config.k_front_omega * front,
                          -reactive.max_omega, reactive.max_omega))
    v = reactive.rover_v_max - abs(front) * (reactive.rover_v_max - reactive.rover_v_min)
    return float(v), omega


__all__ = ["DEFAULT", "FLOW_DEFAULT", "FlowBalanceConfig", "ReactiveConfig", "car_speed_profile", "car_steer",
           "flow_car_steer", "flow_rover_twist", "flow_turn", "rover_twist", "turn_terms"]
