"""The stereo road v2 (issue 22): ``stereo-road-v1``'s road with seeded, varied obstacles.

v1 moves the same three boxes on every seed. Here each seed draws its own obstacle events
(:func:`road_obstacles`): boxes of varied size crossing the lane, boxes standing beside it,
cars ahead that the ego car closes on, oncoming cars in the other lane, and low kerbs along
the road's edge. Every obstacle exists only inside its time window (it appears and vanishes:
the route is scripted, nothing collides) and all windows end by :data:`LAST_OBSTACLE_S`, so
the frames after it are obstacle-free (for fitting the road mapping and setting thresholds).

Frames: road frame of ``stereo-road-v1`` (x along the road, y left, z up); the ego car drives
at ``SPEED_MPS`` along y = ``EGO_Y``, its stereo mount 0.5 m ahead of the body origin.
Obstacle object ids are >= 500 (>= 10 counts as an obstacle for the truth masks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.rng import as_generator
from focalnav.world.scenarios import get_scenario
from focalnav.world.scene import Box, Material, Scene

BASE_SCENARIO = "stereo-road-v1"
SPEED_MPS = 5.0
EGO_Y = -1.5
#: every obstacle's window ends by then; the frames after are obstacle-free
LAST_OBSTACLE_S = 15.5
#: obstacle kinds and how often each is drawn
KINDS = ("crossing", "standing", "lead-car", "oncoming-car", "kerb")
KIND_WEIGHTS = (0.35, 0.2, 0.15, 0.15, 0.15)
_TEXTURES = ("noise", "brick", "gravel", "flat")


@dataclass(frozen=True)
class RoadObstacle:
    """One obstacle event: a box of ``size`` (length along x, width along y, height; m) whose
    footprint centre is ``xy0`` at time ``t0`` and moves at ``velocity`` (m/s), present for
    ``t_on <= t <= t_off`` only."""

    kind: str
    size: tuple[float, float, float]
    xy0: tuple[float, float]
    velocity: tuple[float, float]
    t0: float
    t_on: float
    t_off: float
    material: Material
    object_id: int

    def at(self, t: float) -> Box | None:
        """The box at time ``t`` (s), or None outside the window."""
        if not self.t_on <= t <= self.t_off:
            return None
        dt = t - self.t0
        return Box((self.xy0[0] + self.velocity[0] * dt, self.xy0[1] + self.velocity[1] * dt, self.size[2] / 2),
                   self.size, 0.0, self.material, self.object_id)


def _material(rng: np.random.Generator, kind: str) -> Material:
    tex = "flat" if kind.endswith("car") and rng.uniform() < 0.5 else str(rng.choice(_TEXTURES))
    grey = float(rng.uniform(0.25, 0.9))
    colour = tuple(float(c) for c in rng.uniform(0.4, 1.0, 3))
    return Material(texture=tex, texture_scale_m=float(rng.uniform(0.3, 1.5)), albedo=grey, color=colour)


def road_obstacles(seed: int, *, events: int = 6) -> tuple[RoadObstacle, ...]:
    """The obstacle events of ``seed``: ``events`` events at about 1.2 + 2.3 k s (jittered),
    each of a kind drawn from :data:`KINDS`, placed so that it is 4.5-11 m ahead of the
    camera (inside the ROI) around its event time; seeded independently of the scene's
    roadside blocks and of the sensor noise."""
    if events < 0 or events > 6:
        raise InputError(f"events must be 0..6, got {events}")
    rng = as_generator(np.random.SeedSequence(int(seed), spawn_key=(22, 2)).generate_state(1)[0].item())
    out = []
    for k in range(events):
        tk = 1.2 + 2.3 * k + float(rng.uniform(-0.4, 0.4))
        kind = str(rng.choice(KINDS, p=KIND_WEIGHTS))
        mat = _material(rng, kind)
        cam_x = SPEED_MPS * tk + 0.5  # the camera's x at tk
        dist = float(rng.uniform(5.0, 10.0))
        oid = 500 + k
        if kind == "crossing":  # crosses the ego line at tk, dist ahead
            size = (float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.3, 1.6)))
            v = float(rng.uniform(0.6, 1.6)) * float(rng.choice((-1.0, 1.0)))
            ob = RoadObstacle(kind, size, (cam_x + dist, EGO_Y), (0.0, v), tk, tk - 3.5, tk + 3.5, mat, oid)
        elif kind == "standing":  # beside the path (left or right), the car passes it
            size = (float(rng.uniform(0.4, 1.2)), float(rng.uniform(0.4, 1.2)), float(rng.uniform(0.4, 1.5)))
            side = float(rng.choice((-1.0, 1.0)))
            y = EGO_Y + side * (float(rng.uniform(1.1, 2.4)) + size[1] / 2)
            ob = RoadObstacle(kind, size, (cam_x + dist, y), (0.0, 0.0), tk, tk - 1.5, tk + 1.0, mat, oid)
        elif kind == "lead-car":  # ahead in the lane, slower: the gap shrinks from ~12 m to ~4 m
            size = (4.2, 1.8, float(rng.uniform(1.4, 1.6)))
            closing = float(rng.uniform(1.5, 3.0))
            y = EGO_Y + float(rng.uniform(-0.4, 0.4))
            gap_at_tk = dist + size[0] / 2  # rear bumper dist ahead of the camera at tk
            t_on = tk - (12.0 - dist) / closing
            t_off = tk + (dist - 4.0) / closing
            ob = RoadObstacle(kind, size, (cam_x + gap_at_tk, y), (SPEED_MPS - closing, 0.0), tk, t_on, t_off, mat,
                              oid)
        elif kind == "oncoming-car":  # the other lane, towards the ego car
            size = (4.2, 1.8, float(rng.uniform(1.4, 1.6)))
            v = -float(rng.uniform(3.0, 8.0))
            y = -EGO_Y + float(rng.uniform(-0.3, 0.3))
            rel = SPEED_MPS - v  # closing speed
            ob = RoadObstacle(kind, size, (cam_x + dist + size[0] / 2, y), (v, 0.0), tk, tk - (16.0 - dist) / rel,
                              tk + (dist - 1.0) / rel, mat, oid)
        else:  # a low kerb along the road's edge, on the left or the right
            length, height = float(rng.uniform(5.0, 12.0)), float(rng.uniform(0.08, 0.2))
            side = float(rng.choice((-1.0, 1.0)))
            y = EGO_Y + side * float(rng.uniform(1.3, 2.6))
            ob = RoadObstacle(kind, (length, 0.3, height), (cam_x + dist + length / 2 - 3.0, y), (0.0, 0.0), tk,
                              tk - 1.5, tk + 1.5, mat, oid)
        t_off = min(ob.t_off, LAST_OBSTACLE_S)
        out.append(RoadObstacle(ob.kind, ob.size, ob.xy0, ob.velocity, ob.t0, max(ob.t_on, 0.0), t_off,
                                ob.material, ob.object_id))
    return tuple(out)


def road_scene(seed: int, t: float, obstacles: tuple[RoadObstacle, ...] | None = None) -> Scene:
    """The v2 road at time ``t`` (s): ``stereo-road-v1``'s static road of ``seed`` (verges,
    stripes, roadside blocks and their shadows) with ``obstacles`` (default
    :func:`road_obstacles` of ``seed``) instead of v1's three boxes."""
    static = get_scenario(BASE_SCENARIO).build(int(seed))
    obs = road_obstacles(seed) if obstacles is None else obstacles
    boxes = [b for b in (o.at(float(t)) for o in obs) if b is not None]
    return static.with_primitives(*boxes) if boxes else static
