"""Proximity system, part 2a: the scripted "human" driver of the training data set.

The proximity paper logged the 40 on-sensor features and three IR proximity sensors while a
person drove the RC car around the training rooms; the car's yaw followed a random plan so
that it would not give the obstacles away. Here a scripted "human" (:class:`HumanDriver`)
drives the car instead:

- **what it sees**: the true distances along a horizontal fan of rays (31 rays over +-90 deg,
  at the IR sensors' height, cast with :class:`~focalnav.world.rangecast.RangeCaster`; IR-dark
  surfaces are *seen*, as a person sees them). It does **not** use the IR readings passed to
  the controller, so the data set's targets do not drive its own inputs.
- **reaction delay**: it acts on what it saw ``reaction_s`` (default 0.25 s) ago;
- **noise**: a seeded Ornstein-Uhlenbeck steering wobble (std ``steer_noise_rad``) and a
  seeded, slowly varying throttle between ``min_speed`` and ``max_speed`` (0.9-1.9 m/s),
  slowed near obstacles;
- **plan**: seeded random goal points in the room's free space, replanned when reached (or
  after ``replan_s``); it heads for the goal through the free direction of the fan nearest
  to it (a gap follower), so yaw follows the plan, not only the obstacles. With probability
  ``near_goal_p`` (default 0.5) a goal is placed ``near_goal_m`` (0.3-0.5 m) from a box or
  wall, so the car drives up to obstacles and the IR sensors see them often enough to learn
  from (about 23% of steps with some reading < 0.8 m over seeded 10 s runs, 15% without;
  ``near_goal_p=0`` gives the earlier open-space plan). When boxed in
  (free distance ahead < ``stuck_m``) it reverses for ``reverse_s`` with the wheel turned.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import wrap_angle
from focalnav.world.rangecast import RangeCaster
from focalnav.world.scene import Box, Scene
from focalnav.world.vehicles import AckermannParams, CarCommand, VehicleState


@dataclass(frozen=True)
class DriverConfig:
    """Parameters of :class:`HumanDriver` (stated choices; the paper's driver was a person)."""

    reaction_s: float = 0.25
    steer_noise_rad: float = 0.06
    steer_noise_tau_s: float = 0.5
    min_speed: float = 0.9
    max_speed: float = 1.9
    speed_tau_s: float = 2.0
    memory_s: float = 1.5
    horizon_m: float = 1.6
    margin_m: float = 0.08
    reverse_speed: float = 0.6
    n_rays: int = 31
    fov_deg: float = 180.0
    eye_xyz: tuple[float, float, float] = (0.2, 0.0, 0.08)
    see_m: float = 3.0
    slow_m: float = 0.8
    stuck_m: float = 0.5
    reverse_s: float = 0.8
    goal_reached_m: float = 0.6
    replan_s: float = 8.0
    goal_margin_m: float = 0.6
    lookahead_m: float = 0.8
    near_goal_p: float = 0.5
    near_goal_m: tuple[float, float] = (0.3, 0.5)
    #: reach radius (m) of a goal beside an obstacle; None: ``goal_reached_m``. With the default
    #: 0.6 m the car turns to its next goal ~0.9-1.1 m from the obstacle, mostly outside the IR
    #: sensors' 0.8 m (3% of the steps in range in training room B), so data sets for the
    #: distance networks set it smaller.
    near_goal_reached_m: float | None = None

    def __post_init__(self) -> None:
        if not (0 <= self.reaction_s <= 2 and self.steer_noise_rad >= 0 and self.n_rays >= 3
                and 0 < self.min_speed <= self.max_speed and self.see_m > 0
                and 0 <= self.near_goal_p <= 1 and 0 < self.near_goal_m[0] <= self.near_goal_m[1]
                and (self.near_goal_reached_m is None or self.near_goal_reached_m > 0)):
            raise InputError(f"invalid DriverConfig: {self}")


class HumanDriver:
    """A scripted "human" driver for the RC car: ``driver(t, state, readings) -> CarCommand``.

    Parameters
    ----------
    scene : Scene, the room it drives in (it casts its own rays: what a person sees)
    seed : seed of its plan, noise and throttle profile
    config : DriverConfig
    params : AckermannParams of the car (steering limit, wheelbase)

    ``reversals`` counts the escape manoeuvres, ``goals`` the plan's goal points so far.
    """

    def __init__(self, scene: Scene, *, seed: int = 0, config: DriverConfig | None = None,
                 params: AckermannParams | None = None) -> None:
        self.scene = scene
        self.seed = int(seed)
        self.config = config or DriverConfig()
        self.params = params or AckermannParams()
        self._caster = RangeCaster(scene)
        cfg = self.config
        self._angles = np.deg2rad(np.linspace(-cfg.fov_deg / 2, cfg.fov_deg / 2, cfg.n_rays))
        self._bounds = _free_bounds(scene)
        self._boxes = [p for p in scene.primitives if isinstance(p, Box)]
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(7,)))
        self._seen: deque[tuple[float, np.ndarray]] = deque()  # (time, world points seen)
        self._noise = 0.0
        self._speed_level = float(self._rng.uniform(0, 1))
        self._goal: np.ndarray | None = None
        self._goal_t = 0.0
        self._goal_near = False
        self._reverse_until = -1.0
        self._reverse_steer = 0.0
        self._last_t: float | None = None
        self.reversals = 0
        self.goals: list[tuple[float, float]] = []

    # ------------------------------------------------------------------ perception
    def look(self, state: VehicleState) -> np.ndarray:
        """True distances (m, capped at ``see_m``) along the fan of rays, body angles
        ``self._angles`` (rad, + left), from the eye point."""
        cfg = self.config
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        ex, ey, ez = cfg.eye_xyz
        x, y = state.position[0], state.position[1]
        origin = np.array([x + c * ex - s * ey, y + s * ex + c * ey, state.position[2] + ez])
        a = state.yaw + self._angles
        dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        d = self._caster.distances(np.broadcast_to(origin, dirs.shape), dirs,
                                   max_distance=cfg.see_m, skip_ground=True)
        return np.minimum(d, cfg.see_m)

    # ------------------------------------------------------------------ plan
    def _new_goal(self, p: np.ndarray, t: float) -> None:
        x0, x1, y0, y1 = self._bounds
        cfg = self.config
        m = cfg.goal_margin_m
        best = None
        near = False
        tall = [b for b in self._boxes if b.size[2] > self.params.ground_clearance]
        if cfg.near_goal_p > 0 and self._rng.uniform() < cfg.near_goal_p:
            # a goal beside a box or wall: the car drives up to it (obstacles within IR range)
            lo, hi = cfg.near_goal_m
            for _ in range(200):
                g = np.array([self._rng.uniform(x0 + lo, x1 - lo), self._rng.uniform(y0 + lo, y1 - lo)])
                if np.linalg.norm(g - p) < 1.5:
                    continue
                d = min(_box_distance(b, g) for b in tall) if tall else np.inf
                if lo <= d <= hi:
                    best, near = g, True
                    break
        for _ in range(0 if best is not None else 50):
            g = np.array([self._rng.uniform(x0 + m, x1 - m), self._rng.uniform(y0 + m, y1 - m)])
            if np.linalg.norm(g - p) < 1.5:
                continue
            if all(_box_distance(b, g) > m for b in self._boxes if b.size[2] > self.params.ground_clearance):
                best = g
                break
        if best is None:
            best = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        self._goal, self._goal_t = best, t
        self._goal_near = near
        self.goals.append((float(best[0]), float(best[1])))

    # ------------------------------------------------------------------ control
    def _points(self, state: VehicleState, distances: np.ndarray) -> np.ndarray:
        """World (x, y) of the surfaces a look hit (rays that ran out of sight dropped)."""
        cfg = self.config
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        ex, ey, _ = cfg.eye_xyz
        ox, oy = state.position[0] + c * ex - s * ey, state.position[1] + s * ex + c * ey
        hit = distances < cfg.see_m - 1e-9
        a = state.yaw + self._angles[hit]
        return np.column_stack([ox + distances[hit] * np.cos(a), oy + distances[hit] * np.sin(a)])

    def _arcs(self, state: VehicleState, steers: np.ndarray, lengths: np.ndarray,
              points: np.ndarray) -> np.ndarray:
        """Clearance (m) of the car's body to ``points`` at each distance ``lengths`` (signed:
        negative = backwards) along the arc of each steering angle: (n_steers, n_lengths)."""
        par = self.params
        if len(points) == 0:
            return np.full((len(steers), len(lengths)), np.inf)
        k = np.tan(steers)[:, None] / par.wheelbase
        s = lengths[None, :]
        dyaw = k * s
        small = np.abs(dyaw) < 1e-9
        chord = np.where(small, s, s * np.sinc(dyaw / (2 * np.pi)))
        mid = state.yaw + dyaw / 2
        x = state.position[0] + chord * np.cos(mid)
        y = state.position[1] + chord * np.sin(mid)
        yaw = state.yaw + dyaw
        front = par.length - par.rear_overhang
        offs = np.linspace(-par.rear_overhang + par.width / 2, front - par.width / 2, 3)
        step = (offs[1] - offs[0]) / 2
        radius = math.hypot(par.width / 2, step)
        cx = x[..., None] + np.cos(yaw)[..., None] * offs
        cy = y[..., None] + np.sin(yaw)[..., None] * offs
        d2 = (cx[..., None] - points[:, 0]) ** 2 + (cy[..., None] - points[:, 1]) ** 2
        return np.sqrt(d2.min(axis=(-1, -2))) - radius

    def __call__(self, t: float, state: VehicleState, readings: Mapping[str, Any] | None = None) -> CarCommand:
        cfg, par = self.config, self.params
        dt = 0.02 if self._last_t is None else max(t - self._last_t, 1e-6)
        self._last_t = t
        self._seen.append((t, self._points(state, self.look(state))))
        while len(self._seen) > 1 and self._seen[0][0] < t - cfg.reaction_s - cfg.memory_s:
            self._seen.popleft()
        # what it saw up to reaction_s ago, remembered for memory_s (world points)
        looks = [pts for (ts, pts) in self._seen if ts <= t - cfg.reaction_s + 1e-9] or [self._seen[0][1]]
        points = np.concatenate(looks[::-1][::3])
        p = np.array(state.position[:2], float)
        reach = cfg.near_goal_reached_m if self._goal_near and cfg.near_goal_reached_m is not None \
            else cfg.goal_reached_m
        if self._goal is None or np.linalg.norm(self._goal - p) < reach or \
                t - self._goal_t > cfg.replan_s:
            self._new_goal(p, t)
        assert self._goal is not None
        # noise processes (exact OU discretisation)
        a = math.exp(-dt / cfg.steer_noise_tau_s)
        self._noise = a * self._noise + cfg.steer_noise_rad * math.sqrt(1 - a * a) * self._rng.standard_normal()
        b = math.exp(-dt / cfg.speed_tau_s)
        self._speed_level = float(np.clip(b * self._speed_level + (1 - b) * 0.5
                                          + 0.35 * math.sqrt(1 - b * b) * self._rng.standard_normal(), 0, 1))
        steers = np.linspace(-par.max_steer, par.max_steer, 9)
        if t < self._reverse_until:
            back = self._arcs(state, np.array([self._reverse_steer]), -np.linspace(0.05, 0.3, 6), points)
            if back.min() > cfg.margin_m / 2:
                return CarCommand(self._reverse_steer, -cfg.reverse_speed)
            self._reverse_until = -1.0
        lengths = np.linspace(0.1, cfg.horizon_m, 15)
        clear = self._arcs(state, steers, lengths, points)
        blocked = clear < cfg.margin_m
        free = np.where(blocked.any(axis=1), lengths[np.argmax(blocked, axis=1)] - lengths[0], cfg.horizon_m)
        if free.max() < cfg.stuck_m:
            back = self._arcs(state, steers[[0, -1]], -np.linspace(0.05, 0.4, 8), points).min(axis=1)
            if back.max() > cfg.margin_m / 2:
                self._reverse_until = t + cfg.reverse_s
                # reversing with the wheel turned away from the goal points the nose to it
                g = self._goal - p
                bearing = float(wrap_angle(math.atan2(g[1], g[0]) - state.yaw))
                pick = 0 if bearing > 0 else 1
                if back[pick] <= cfg.margin_m / 2:
                    pick = 1 - pick
                self._reverse_steer = float(steers[[0, -1]][pick])
                self.reversals += 1
                return CarCommand(self._reverse_steer, -cfg.reverse_speed)
        g = self._goal - p
        bearing = float(wrap_angle(math.atan2(g[1], g[0]) - state.yaw))
        want = math.atan(2 * par.wheelbase * math.sin(bearing) / cfg.lookahead_m)
        if abs(bearing) > math.pi / 2:
            want = math.copysign(par.max_steer, bearing)
        # a person keeps to the way it wants unless that runs into something
        min_clear = np.where(np.isfinite(clear), clear, 10.0).min(axis=1)
        score = (free / cfg.horizon_m) * 3.0 + np.minimum(min_clear, 0.6) - np.abs(steers - want) / par.max_steer
        pick = int(np.argmax(score))
        steer = float(np.clip(steers[pick] + self._noise, -par.max_steer, par.max_steer))
        speed = cfg.min_speed + (cfg.max_speed - cfg.min_speed) * self._speed_level
        room = float(free[pick])
        if room < cfg.slow_m:
            speed = cfg.min_speed * max(room / cfg.slow_m, 0.4)
        return CarCommand(steer, float(speed))


def _free_bounds(scene: Scene) -> tuple[float, float, float, float]:
    """The interior of the room (x0, x1, y0, y1): inside the wall boxes (object ids 10-13
    in the scenario builders; otherwise the extent of all boxes)."""
    walls = [p for p in scene.primitives if isinstance(p, Box) and 10 <= p.object_id <= 13]
    boxes = walls or [p for p in scene.primitives if isinstance(p, Box)]
    if not boxes:
        return (-3.0, 3.0, -3.0, 3.0)
    if walls:
        xs = sorted(b.center[0] for b in walls if b.size[0] < b.size[1])
        ys = sorted(b.center[1] for b in walls if b.size[1] < b.size[0])
        if len(xs) == 2 and len(ys) == 2:
            return (xs[0] + 0.05, xs[1] - 0.05, ys[0] + 0.05, ys[1] - 0.05)
    cx = [b.center[0] for b in boxes]
    cy = [b.center[1] for b in boxes]
    return (min(cx), max(cx), min(cy), max(cy))


def _box_distance(box: Box, p: np.ndarray) -> float:
    """Distance (m) from point p (x, y) to the footprint of a (yawed) box."""
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    dx, dy = p[0] - box.center[0], p[1] - box.center[1]
    qx, qy = abs(c * dx + s * dy) - box.size[0] / 2, abs(-s * dx + c * dy) - box.size[1] / 2
    return float(math.hypot(max(qx, 0), max(qy, 0)) + min(max(qx, qy), 0))


__all__ = ["DriverConfig", "HumanDriver"]
