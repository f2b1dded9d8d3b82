"""``focalnav/LaserCourse-v1``: drive the laser paper's robot round its obstacle course.

The set-up of :mod:`focalnav.systems.laser.avoid`: the tracked robot (``diff-rover``) starts at
``laser-course-v2``'s start with a seeded jitter, in a seeded course with
:data:`~focalnav.systems.laser.avoid.N_OBJECTS` extra obstacles placed on its route. Each step
(15 Hz, the course's rate) the webcam frame with the two red laser dots is rendered through the
webcam model, the dots are detected and ranged by the paper's calibrated pipeline (robust
detector, PCHIP calibration: :func:`~focalnav.systems.laser.avoid.make_pipeline`, calibrated
once per process on the simulated rig), and the three sonars are read.

Observation (``observation=``)
    ``"ranges"``: ndarray (5,) float32, m: the left and right laser-dot obstacle distances
    (the calibrated maximum where nothing is in range, e.g. no dot found) and the left, right and
    rear sonar ranges (their maximum, 4 m, where nothing echoes); ``"image"``: ndarray
    (240, 320, 3) uint8, the webcam frame; ``"both"``: a dict with both.
Action
    ndarray (2,) in [-1, 1]: forward speed as a fraction of ``max_speed_mps`` and yaw rate as a
    fraction of ``max_yaw_rate`` (+ left).
Reward
    Distance driven forward this step (m; reversing counts negative), ``-collision_penalty``
    more at a collision.
Termination
    At a collision; truncation after ``duration_s``.
Info
    ``t_s``, ``x_m``, ``y_m``, ``yaw_rad``, ``laser_status`` (the two dots' ranging status:
    ``ok``, ``near``, ``far``, ``missing``), ``true_distance_m`` (ndarray (2,), the dots' true
    front distances, m, inf where a dot hits nothing), ``collided``, ``object_id``,
    ``episode_seed``.
"""

from __future__ import annotations

import functools
import math
from typing import Any, ClassVar

import numpy as np

from focalnav.core.errors import InputError
from focalnav.envs._base import (
    check_choice,
    check_positive,
    clip_action,
    gym,
    image_box,
    spaces,
    unit_box,
)
from focalnav.systems.laser.avoid import Pipeline, course_objects, make_pipeline
from focalnav.systems.laser.sim import SCENARIOS, WebcamConfig, render_laser_frame, rig
from focalnav.world.collision import CollisionChecker
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import component_seed, sensor_rng
from focalnav.world.vehicles import TwistCommand, VehicleState, make_vehicle

OBSERVATIONS = ("ranges", "image", "both")
SONARS = ("sonar-left", "sonar-right", "sonar-rear")


@functools.lru_cache(maxsize=1)
def course_pipeline() -> Pipeline:
    """The paper's best pipeline (robust detector, PCHIP), calibrated once per process."""
    return make_pipeline("best", "robust", "pchip")


class LaserCourseEnv(gym.Env):
    """See the module docstring.

    Parameters
    ----------
    observation : {"ranges", "image", "both"}
    lighting : {"normal", "dark"}
        ``laser-course-v2`` or ``laser-course-dark-v2`` (v1's course with its pointers
        turned outwards: the beams this environment always used).
    duration_s : float
        Episode length before truncation (s).
    max_speed_mps, max_yaw_rate : float
        Full-scale forward speed (m/s) and yaw rate (rad/s) of the action.
    collision_penalty : float
    render_mode : {None, "rgb_array"}
        ``render()`` returns the webcam frame (240, 320, 3) uint8.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, *, observation: str = "ranges", lighting: str = "normal",
                 duration_s: float = 30.0, max_speed_mps: float = 0.5, max_yaw_rate: float = 2.0,
                 collision_penalty: float = 10.0, render_mode: str | None = None) -> None:
        self.observation = check_choice("observation", observation, OBSERVATIONS)
        self.lighting = check_choice("lighting", lighting, tuple(SCENARIOS))
        self.duration_s = check_positive("duration_s", duration_s)
        self.max_speed_mps = check_positive("max_speed_mps", max_speed_mps)
        self.max_yaw_rate = check_positive("max_yaw_rate", max_yaw_rate)
        self.collision_penalty = float(collision_penalty)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._scenario = get_scenario(SCENARIOS[self.lighting])
        self._mount, self._pointers = rig(self._scenario)
        self._webcam = WebcamConfig()
        self._pipeline = course_pipeline()
        self._rate_hz = float(self._scenario.rate_hz)
        self._max_steps = round(self.duration_s * self._rate_hz)
        mounts = {m.name: m for m in self._scenario.sensors}
        missing = [n for n in SONARS if n not in mounts]
        if missing:
            raise InputError(f"scenario {self._scenario.id} lacks sonars {missing}")
        self._sonar_mounts = mounts
        self._laser_max = float(self._pipeline.calibration.distances_m.max())
        self._sonar_max = float(make_sensor("sonar").config.max_range_m)
        high = np.array([self._laser_max] * 2 + [self._sonar_max] * 3, dtype=np.float32)
        self._ranges_high = high
        ranges = spaces.Box(np.zeros(5, np.float32), high, dtype=np.float32)
        img = image_box(self._mount.height, self._mount.width, 3)
        self.observation_space = {"ranges": ranges, "image": img,
                                  "both": spaces.Dict({"ranges": ranges, "image": img})}[observation]
        self.action_space = unit_box(2)
        self._rgb: np.ndarray | None = None

    def _observe(self) -> tuple[Any, dict[str, Any]]:
        st = self._state
        frame = render_laser_frame(self._scene, self._mount, self._pointers, st.body2world,
                                   webcam=self._webcam, rng=self._cam_rng, gain=self._gain)
        self._rgb = frame.rgb
        d, status, _ = self._pipeline.distances(frame.rgb)
        lasers = [min(v, self._laser_max) if math.isfinite(v) else self._laser_max for v in d]
        sonars = []
        for n in SONARS:
            r = self._sensors[n].read(self._scene, st, self._rngs[n])
            sonars.append(r.range_m if r.valid else self._sonar_max)
        ranges = np.clip(np.array(lasers + sonars, dtype=np.float32), 0.0, self._ranges_high)
        out = {"ranges": ranges, "image": frame.rgb.copy()}
        obs = out if self.observation == "both" else out[self.observation]
        extra = {"laser_status": tuple(status), "true_distance_m": np.array(frame.true_distance_m,
                                                                             dtype=np.float64)}
        return obs, extra

    def _info(self, hit: Any, extra: dict[str, Any]) -> dict[str, Any]:
        st = self._state
        return {"t_s": float(st.t), "x_m": float(st.position[0]), "y_m": float(st.position[1]),
                "yaw_rad": float(st.yaw), **extra, "collided": bool(hit.collided),
                "object_id": int(hit.object_id) if hit.collided else 0,
                "episode_seed": self._seed}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._seed = s = int(self.np_random.integers(0, 2**31 - 1))
        self._scene = self._scenario.scene(s).with_primitives(*course_objects(s))
        self._gain = self._webcam.gain(self._scene.lighting.brightness)
        self._veh = make_vehicle(self._scenario.vehicle)
        start_rng = component_seed(s, 41)
        x0, y0, _, yaw0 = self._scenario.start
        state = VehicleState(position=(x0, y0 + float(start_rng.uniform(-0.15, 0.15)), 0.0),
                             yaw=yaw0 + float(start_rng.uniform(-0.2, 0.2)))
        self._state = self._veh.reset(state, seed=component_seed(s, 0))
        self._sensors = {n: make_sensor("sonar", sensor2body=self._sonar_mounts[n].sensor2body)
                         for n in SONARS}
        self._rngs = {n: sensor_rng(s, n) for n in SONARS}
        for n, sensor in self._sensors.items():
            sensor.reset(self._rngs[n])
        self._cam_rng = component_seed(s, 42)
        self._checker = CollisionChecker(self._scene, self._veh.footprint)
        self._steps = 0
        obs, extra = self._observe()
        return obs, self._info(self._checker.check(self._state), extra)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = clip_action(self.action_space, action)
        before = np.asarray(self._state.position[:2], dtype=np.float64)
        yaw = float(self._state.yaw)
        cmd = TwistCommand(v=float(a[0]) * self.max_speed_mps, omega=float(a[1]) * self.max_yaw_rate)
        self._state = self._veh.step(cmd, 1.0 / self._rate_hz)
        self._steps += 1
        hit = self._checker.check(self._state)
        obs, extra = self._observe()
        moved = np.asarray(self._state.position[:2], dtype=np.float64) - before
        forward = float(moved @ np.array([math.cos(yaw), math.sin(yaw)]))
        reward = forward - (self.collision_penalty if hit.collided else 0.0)
        terminated = bool(hit.collided)
        truncated = bool(not terminated and self._steps >= self._max_steps)
        return obs, float(reward), terminated, truncated, self._info(hit, extra)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._rgb is None:
            return None
        return self._rgb.copy()
