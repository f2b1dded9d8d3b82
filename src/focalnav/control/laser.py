"""The laser paper's avoidance decisions and the manoeuvres that carry them out.

Decisions (:func:`decide`, paper section 3)
-------------------------------------------
With ``d_left`` and ``d_right`` the two dots' distances (m; ``inf`` for a dot that sees
nothing within range):

- both at least ``stop_m`` (the paper's 0.3 m): ``"forward"``;
- otherwise, if they are equal within ``equal_tol_m``: ``"reverse"`` -- back up and turn to a
  random side (the paper: "if the two distances are equal, the robot simply backs up and turns
  to one side in random"), by ``max_turn``;
- otherwise turn towards the side with the larger distance (``"turn-left"`` /
  ``"turn-right"``) by ``min_turn + (max_turn - min_turn) * exp(-|d_left - d_right| /
  diff_scale_m)`` -- "the bigger the difference between the two the smaller the rotation
  angle". The paper gives no angles; these are ours.

Manoeuvres (:class:`LaserAvoidController`)
------------------------------------------
A small state machine over ``(t, state, readings)``: ``cruise`` (the caller's controller, e.g.
route following) until a decision other than forward; ``turn`` in place to the decided
heading; ``reverse`` at ``reverse_speed`` for ``reverse_m`` (stopped early when the rear sonar
reads less than ``rear_stop_m``), then a turn whose side is random unless a side sonar reads
less than ``side_clear_m`` (then away from it: the paper's side and rear sonars "detect and
avoid obstacles that are not in view of the camera ... when the robot is backing up"); then
``escape``: straight ahead for ``escape_m`` with the lasers still watched, then ``cruise``. A turn that ends with a dot
still nearer than ``clear_m`` goes on by ``extra_turn_deg`` (at most ``max_extra_turns``
times): the paper turns "to a particular direction" and drives on; turning until the dots
are clear is ours, and so is holding a dot's last distance below ``clear_m`` for ``hold_s``
when it vanishes (dots leave the picture at very close range).
While cruising, a side sonar below ``side_clear_m`` vetoes turns towards its side, and one below
``side_stop_m`` steers away.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.geometry import wrap_angle
from focalnav.core.rng import RngLike, as_generator

ACTIONS = ("forward", "turn-left", "turn-right", "reverse")


@dataclass(frozen=True)
class LaserDecisionConfig:
    """Thresholds and manoeuvre settings (distances m, angles deg, speeds m/s, rad/s)."""

    stop_m: float = param(0.3, "obstacle distance at which the robot stops and turns (paper: 0.3 m)", gt=0)
    equal_tol_m: float = param(0.02, "distances closer than this count as equal", ge=0)
    min_turn_deg: float = param(25.0, "rotation for a very large left/right difference", gt=0, le=180)
    max_turn_deg: float = param(90.0, "rotation for equal distances", gt=0, le=180)
    diff_scale_m: float = param(0.1, "difference over which the rotation falls off", gt=0)
    turn_rate: float = param(1.5, "in-place turn rate (rad/s)", gt=0, le=10)
    reverse_m: float = param(0.15, "how far to back up", ge=0)
    reverse_speed: float = param(0.15, "backing-up speed", gt=0)
    escape_m: float = param(0.25, "drive after a turn before cruising again", ge=0)
    clear_m: float = param(0.45, "after a turn, both distances must exceed this, else turn on", ge=0)
    extra_turn_deg: float = param(20.0, "each further turn when not clear", gt=0, le=180)
    max_extra_turns: int = param(8, "further turns at most", ge=0)
    hold_s: float = param(0.5, "a vanished dot keeps its last distance below clear_m this long (s)", ge=0)
    cruise_speed: float = param(0.3, "forward speed when escaping", gt=0)
    rear_stop_m: float = param(0.12, "rear sonar reading that stops backing up", ge=0)
    side_clear_m: float = param(0.3, "side sonar reading that picks the turn side when backing up and vetoes cruise turns towards it", ge=0)
    side_stop_m: float = param(0.1, "side sonar reading that steers away while cruising", ge=0)

    def __post_init__(self) -> None:
        validate(self)
        if self.min_turn_deg > self.max_turn_deg:
            raise InputError("min_turn_deg must not exceed max_turn_deg")


@dataclass(frozen=True)
class Decision:
    """What to do about the two distances.

    Attributes
    ----------
    action : one of :data:`ACTIONS`
    turn_rad : float, signed rotation (+ left, counter-clockwise), 0 for forward; for
        ``"reverse"`` the turn after backing up (its side random)
    """

    action: str
    turn_rad: float


def _distance(value: Any, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {value!r}") from None
    if math.isnan(v) or v < 0:
        raise InputError(f"{what} must be >= 0 m or inf (no obstacle), got {v}")
    return v


def turn_angle(d_left: float, d_right: float, config: LaserDecisionConfig) -> float:
    """Unsigned rotation (rad) for two distances: smaller the bigger their difference."""
    diff = abs(d_left - d_right)
    lo, hi = math.radians(config.min_turn_deg), math.radians(config.max_turn_deg)
    if math.isinf(diff):
        return lo
    return lo + (hi - lo) * math.exp(-diff / config.diff_scale_m)


def decide(d_left: float, d_right: float, config: LaserDecisionConfig | None = None, *,
           rng: RngLike = None) -> Decision:
    """The paper's decision from the left and right distances (m; ``inf`` = nothing seen)."""
    cfg = config or LaserDecisionConfig()
    dl, dr = _distance(d_left, "d_left"), _distance(d_right, "d_right")
    if min(dl, dr) >= cfg.stop_m:
        return Decision("forward", 0.0)
    if abs(dl - dr) <= cfg.equal_tol_m:
        side = 1.0 if as_generator(rng).random() < 0.5 else -1.0
        return Decision("reverse", side * math.radians(cfg.max_turn_deg))
    angle = turn_angle(dl, dr, cfg)
    if dl > dr:
        return Decision("turn-left", angle)
    return Decision("turn-right", -angle)


def _sonar(readings: Mapping[str, Any], name: str) -> float:
    r = readings.get(name)
    if r is None:
        return math.inf
    d = float(getattr(r, "range_m", math.inf))
    return d if getattr(r, "valid", True) else math.inf


class LaserAvoidController:
    """Carries out :func:`decide`'s decisions (see the module docstring).

    Parameters
    ----------
    cruise : callable ``(t, state, readings) -> command`` with ``command.v`` and ``.omega``
        (``readings`` maps sensor names to readings; ``sonar-left``, ``sonar-right`` and
        ``sonar-rear`` RangeReadings are used when present)
        (a rover TwistCommand), used while no obstacle is near
    laser : callable ``() -> (d_left, d_right)``, the latest distances (m, inf = none)
    make_command : callable ``(v, omega) -> command``
    config : LaserDecisionConfig
    rng : seed or Generator of the random turn sides
    """

    def __init__(self, cruise: Callable, laser: Callable[[], tuple[float, float]],
                 make_command: Callable[[float, float], Any], config: LaserDecisionConfig | None = None,
                 *, rng: RngLike = None) -> None:
        self.cruise = cruise
        self.laser = laser
        self.make_command = make_command
        self.config = config or LaserDecisionConfig()
        self._seed = rng
        self.reset()

    def reset(self) -> None:
        self.rng = as_generator(self._seed)
        self.mode = "cruise"
        self.target_yaw = 0.0
        self.pending_turn = 0.0
        self.turn_sign = 1.0
        self.extra_turns = 0
        self.start_xy = (0.0, 0.0)
        self._held = [(-math.inf, math.inf), (-math.inf, math.inf)]
        self.decisions: list[tuple[float, str, float]] = []  # (t, action, turn_rad)
        if hasattr(self.cruise, "reset"):
            self.cruise.reset()

    def _travelled(self, state: Any) -> float:
        return math.hypot(state.position[0] - self.start_xy[0], state.position[1] - self.start_xy[1])

    def _begin_turn(self, state: Any, angle: float, *, keep: bool = False) -> None:
        self.mode = "turn"
        self.target_yaw = float(wrap_angle(state.yaw + angle))
        self.turn_sign = math.copysign(1.0, angle) if angle else 1.0
        if not keep:
            self.extra_turns = 0

    def distances(self, t: float) -> tuple[float, float]:
        """The latest two distances, a vanished dot keeping its last distance below
        ``clear_m`` for ``hold_s`` (a dot lost at close range is not a clear way)."""
        out = []
        for k, d in enumerate(self.laser()):
            d = float(d)
            last_t, last_d = self._held[k]
            if math.isfinite(d):
                self._held[k] = (t, d)
            elif last_d < self.config.clear_m and t - last_t <= self.config.hold_s:
                d = last_d
            out.append(d)
        return out[0], out[1]

    def __call__(self, t: float, state: Any, readings: Mapping[str, Any]) -> Any:
        cfg = self.config
        dl, dr = self.distances(float(t))
        if self.mode in ("cruise", "escape"):
            dec = decide(dl, dr, cfg, rng=self.rng)
            if dec.action != "forward":
                self.decisions.append((float(t), dec.action, dec.turn_rad))
                if dec.action == "reverse":
                    self.mode = "reverse"
                    self.pending_turn = dec.turn_rad
                    self.start_xy = (state.position[0], state.position[1])
                else:
                    self._begin_turn(state, dec.turn_rad)
        if self.mode == "reverse":
            done = self._travelled(state) >= cfg.reverse_m
            if done or _sonar(readings, "sonar-rear") < cfg.rear_stop_m:
                left, right = _sonar(readings, "sonar-left"), _sonar(readings, "sonar-right")
                angle = abs(self.pending_turn)
                if min(left, right) < cfg.side_clear_m and left != right:
                    angle = angle if left > right else -angle
                else:
                    angle = math.copysign(angle, self.pending_turn)
                self._begin_turn(state, angle)
            else:
                return self.make_command(-cfg.reverse_speed, 0.0)
        if self.mode == "turn":
            err = float(wrap_angle(self.target_yaw - state.yaw))
            if abs(err) > math.radians(3.0):
                self.turn_sign = math.copysign(1.0, err)
                return self.make_command(0.0, self.turn_sign * cfg.turn_rate)
            if min(dl, dr) < cfg.clear_m and self.extra_turns < cfg.max_extra_turns:
                # not clear yet: keep turning the same way
                self.extra_turns += 1
                self._begin_turn(state, self.turn_sign * math.radians(cfg.extra_turn_deg), keep=True)
                return self.make_command(0.0, self.turn_sign * cfg.turn_rate)
            self.mode = "escape"
            self.start_xy = (state.position[0], state.position[1])
        left, right = _sonar(readings, "sonar-left"), _sonar(readings, "sonar-right")
        if self.mode == "escape":
            if self._travelled(state) < cfg.escape_m:
                return self.make_command(cfg.cruise_speed, 0.0)
            self.mode = "cruise"
        cmd = self.cruise(t, state, readings)
        if min(left, right) < cfg.side_stop_m:
            return self.make_command(float(cmd.v), cfg.turn_rate * (-1.0 if left < right else 1.0))
        omega = float(cmd.omega)
        if (omega > 0 and left < cfg.side_clear_m) or (omega < 0 and right < cfg.side_clear_m):
            return self.make_command(float(cmd.v), 0.0)  # do not turn into what the sonar sees
        return cmd


__all__ = ["ACTIONS", "Decision", "LaserAvoidController", "LaserDecisionConfig", "decide", "turn_angle"]
