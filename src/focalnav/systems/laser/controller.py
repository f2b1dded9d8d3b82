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

Obstacle memory (ours; off unless ``memory_s > 0``)
---------------------------------------------------
The two beams see only two points ahead and the side sonars only abeam, so an obstacle at a
front corner (about +-45 deg off the heading) is seen by neither once the robot has turned
past it. The paper's robot records "the current Cartesian location at which it detects an
obstacle" with its own location, for its map; the memory keeps those locations for
``memory_s`` and lets the decisions use them. Each step, every ranged dot (its estimated front
distance put on its beam, :class:`Beam`) and every side-sonar echo nearer than
``memory_sonar_m`` (put on the sonar's axis) is stored as a world point, from the robot's pose
at that step (``state.position``, ``state.yaw``: the robot's odometry). A remembered point
that now lies in the robot's path -- body y within ``body_half_width_m + memory_margin_m``,
at a front distance ``x - body_front_m >= -memory_margin_m`` -- counts as a reading of the
left (y > 0) or right dot at that front distance (the nearer of it and the dot's own), so
the paper's rules decide on what the beams see now and what they saw a moment ago: the robot
does not drive or turn back into an obstacle it has just ranged or passed. With the memory,
an in-place turn that would sweep the body (grown by ``sweep_margin_m``) deeper over a
remembered point (:meth:`LaserAvoidController.turn_blocked`, checked in 1 deg steps) goes the
other way, or backs up first when both ways would (at most ``max_reverses`` times per
decision; so does a turn that meets such a point on its way), and backing up stops before a
remembered point behind the body (:meth:`LaserAvoidController.rear_blocked`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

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
    memory_s: float = param(0.0, "how long ranged obstacle points are remembered (s); 0: no memory (the paper)", ge=0)
    memory_sonar_m: float = param(0.6, "side-sonar echoes nearer than this go into the memory", ge=0)
    memory_margin_m: float = param(0.05, "clearance beyond the body's half width a remembered point must keep", ge=0)
    body_half_width_m: float = param(0.13, "half the robot's width (memory)", gt=0)
    body_front_m: float = param(0.15, "body x of the robot's front, where the dots' distances start (memory)", gt=0)
    sweep_margin_m: float = param(0.03, "an in-place turn must keep remembered points this far off the body; < 0: no check", le=0.5)
    max_reverses: int = param(2, "backing-ups in a row that a blocked turn may start", ge=0)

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


@dataclass(frozen=True)
class Beam:
    """A laser beam in the body frame's horizontal plane (m): it starts at ``origin_xy`` and
    points along ``direction_xy`` (forward component > 0)."""

    origin_xy: tuple[float, float]
    direction_xy: tuple[float, float]

    def __post_init__(self) -> None:
        vals = (*self.origin_xy, *self.direction_xy)
        if len(vals) != 4 or not all(math.isfinite(float(v)) for v in vals) or self.direction_xy[0] <= 0:
            raise InputError(f"a beam needs a finite origin and a forward direction, got {self}")

    def point(self, front_distance_m: float, front_x: float) -> tuple[float, float]:
        """The body-frame point of the beam at front distance ``front_distance_m``."""
        x = front_x + front_distance_m
        s = (x - self.origin_xy[0]) / self.direction_xy[0]
        return x, self.origin_xy[1] + s * self.direction_xy[1]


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
    beams : (left, right) :class:`Beam`, needed when ``config.memory_s > 0``
    sonar_mounts : mapping of ``sonar-left`` / ``sonar-right`` to their body-frame
        ``(x, y, yaw)`` (m, rad); their echoes go into the memory (none if not given)
    """

    def __init__(self, cruise: Callable, laser: Callable[[], tuple[float, float]],
                 make_command: Callable[[float, float], Any], config: LaserDecisionConfig | None = None,
                 *, rng: RngLike = None, beams: Sequence[Beam] | None = None,
                 sonar_mounts: Mapping[str, tuple[float, float, float]] | None = None) -> None:
        self.cruise = cruise
        self.laser = laser
        self.make_command = make_command
        self.config = config or LaserDecisionConfig()
        if self.config.memory_s > 0 and (beams is None or len(beams) != 2):
            raise InputError("the obstacle memory (memory_s > 0) needs the two beams (left, right)")
        self.beams = tuple(beams) if beams is not None else None
        self.sonar_mounts = {k: tuple(float(v) for v in m) for k, m in (sonar_mounts or {}).items()
                             if k in ("sonar-left", "sonar-right")}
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
        self._raw = (math.inf, math.inf)
        self.memory: deque[tuple[float, float, float]] = deque()  # (t, x, y) world frame
        self.reverses = 0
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
        self._raw = tuple(float(d) for d in self.laser())
        for k, d in enumerate(self._raw):
            d = float(d)
            last_t, last_d = self._held[k]
            if math.isfinite(d):
                self._held[k] = (t, d)
            elif last_d < self.config.clear_m and t - last_t <= self.config.hold_s:
                d = last_d
            out.append(d)
        return out[0], out[1]

    def remember(self, t: float, state: Any, readings: Mapping[str, Any]) -> None:
        """Store this step's ranged dots and near side-sonar echoes as world points and forget
        those older than ``memory_s``."""
        cfg = self.config
        while self.memory and t - self.memory[0][0] > cfg.memory_s:
            self.memory.popleft()
        pts = []
        if self.beams is not None:
            for beam, d in zip(self.beams, self._raw, strict=True):
                if math.isfinite(d):
                    pts.append(beam.point(d, cfg.body_front_m))
        for name, (sx, sy, syaw) in self.sonar_mounts.items():
            r = _sonar(readings, name)
            if r < cfg.memory_sonar_m:
                pts.append((sx + r * math.cos(syaw), sy + r * math.sin(syaw)))
        if pts:
            c, s = math.cos(state.yaw), math.sin(state.yaw)
            x0, y0 = float(state.position[0]), float(state.position[1])
            for bx, by in pts:
                self.memory.append((t, x0 + c * bx - s * by, y0 + s * bx + c * by))

    def memory_distances(self, state: Any) -> tuple[float, float]:
        """(left, right) front distance (m) of the nearest remembered point in the robot's
        path on each side (``inf``: none)."""
        cfg = self.config
        if not self.memory:
            return math.inf, math.inf
        m = np.array(self.memory, dtype=float)
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        dx, dy = m[:, 1] - float(state.position[0]), m[:, 2] - float(state.position[1])
        bx, by = c * dx + s * dy, -s * dx + c * dy
        front = bx - cfg.body_front_m
        inside = (front >= -cfg.memory_margin_m) & (np.abs(by) <= cfg.body_half_width_m + cfg.memory_margin_m)
        out = []
        for side in (by >= 0, by < 0):
            sel = inside & side
            out.append(float(max(front[sel].min(), 0.0)) if sel.any() else math.inf)
        return out[0], out[1]

    def turn_blocked(self, state: Any, angle: float) -> bool:
        """Whether turning in place by ``angle`` (rad, + left) sweeps the body (grown by
        ``sweep_margin_m``) deeper over a remembered point than it is now (never without
        memory or with ``sweep_margin_m < 0``)."""
        cfg = self.config
        if cfg.memory_s <= 0 or cfg.sweep_margin_m < 0 or not self.memory or angle == 0:
            return False
        m = np.array(self.memory, dtype=float)
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        dx, dy = m[:, 1] - float(state.position[0]), m[:, 2] - float(state.position[1])
        bx, by = c * dx + s * dy, -s * dx + c * dy
        hx = cfg.body_front_m + cfg.sweep_margin_m
        hy = cfg.body_half_width_m + cfg.sweep_margin_m
        near = np.hypot(bx, by) <= math.hypot(hx, hy)
        if not near.any():
            return False
        bx, by = bx[near], by[near]
        phis = np.linspace(0.0, angle, max(2, math.ceil(abs(angle) / math.radians(1.0)) + 1))
        cp, sp = np.cos(phis)[:, None], np.sin(phis)[:, None]
        x, y = cp * bx + sp * by, -sp * bx + cp * by  # the points in the turned body's frame
        pen = np.minimum(hx - np.abs(x), hy - np.abs(y))  # > 0: inside the grown body
        return bool(np.any((pen[1:].max(axis=0) > 0) & (pen[1:].max(axis=0) > np.maximum(pen[0], 0) + 1e-3)))

    def rear_blocked(self, state: Any) -> bool:
        """Whether a remembered point lies within ``sweep_margin_m`` + 5 cm behind the body
        (backing up would run into it; never without memory or with ``sweep_margin_m < 0``)."""
        cfg = self.config
        if cfg.memory_s <= 0 or cfg.sweep_margin_m < 0 or not self.memory:
            return False
        m = np.array(self.memory, dtype=float)
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        dx, dy = m[:, 1] - float(state.position[0]), m[:, 2] - float(state.position[1])
        bx, by = c * dx + s * dy, -s * dx + c * dy
        behind = (bx <= -cfg.body_front_m + 0.05) & (bx >= -cfg.body_front_m - cfg.sweep_margin_m - 0.05)
        return bool(np.any(behind & (np.abs(by) <= cfg.body_half_width_m + cfg.sweep_margin_m)))

    def _start_reverse(self, state: Any, turn: float) -> None:
        self.mode = "reverse"
        self.pending_turn = turn
        self.reverses += 1
        self.start_xy = (state.position[0], state.position[1])

    def _free_turn(self, state: Any, angle: float) -> float | None:
        """``angle``, else the same turn the other way when only that one keeps clear of the
        remembered points, else None (both sweep into something)."""
        if not self.turn_blocked(state, angle):
            return angle
        if not self.turn_blocked(state, -angle):
            return -angle
        return None

    def __call__(self, t: float, state: Any, readings: Mapping[str, Any]) -> Any:
        cfg = self.config
        dl, dr = self.distances(float(t))
        if cfg.memory_s > 0:
            self.remember(float(t), state, readings)
            ml, mr = self.memory_distances(state)
            dl, dr = min(dl, ml), min(dr, mr)
        if self.mode in ("cruise", "escape"):
            dec = decide(dl, dr, cfg, rng=self.rng)
            if dec.action != "forward":
                self.decisions.append((float(t), dec.action, dec.turn_rad))
                self.reverses = 0
                if dec.action == "reverse":
                    self._start_reverse(state, dec.turn_rad)
                else:
                    angle = self._free_turn(state, dec.turn_rad)
                    if angle is None and self.reverses < cfg.max_reverses:
                        self._start_reverse(state, dec.turn_rad)
                    else:
                        self._begin_turn(state, dec.turn_rad if angle is None else angle)
        if self.mode == "reverse":
            done = self._travelled(state) >= cfg.reverse_m
            if done or _sonar(readings, "sonar-rear") < cfg.rear_stop_m or self.rear_blocked(state):
                left, right = _sonar(readings, "sonar-left"), _sonar(readings, "sonar-right")
                angle = abs(self.pending_turn)
                if min(left, right) < cfg.side_clear_m and left != right:
                    angle = angle if left > right else -angle
                else:
                    angle = math.copysign(angle, self.pending_turn)
                free = self._free_turn(state, angle)
                self._begin_turn(state, angle if free is None else free)
            else:
                return self.make_command(-cfg.reverse_speed, 0.0)
        if self.mode == "turn":
            err = float(wrap_angle(self.target_yaw - state.yaw))
            if abs(err) > math.radians(3.0):
                self.turn_sign = math.copysign(1.0, err)
                step = self.turn_sign * min(abs(err), math.radians(15.0))
                if self.reverses < cfg.max_reverses and self.turn_blocked(state, step):
                    # the turn would sweep into a remembered point: back up first
                    self._start_reverse(state, err)
                    return self.make_command(-cfg.reverse_speed, 0.0)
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


__all__ = ["ACTIONS", "Beam", "Decision", "LaserAvoidController", "LaserDecisionConfig", "decide", "turn_angle"]
