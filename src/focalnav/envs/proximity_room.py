"""``focalnav/ProximityRoom-v1``: learn collision avoidance from a simulated PPA's features.

The proximity paper's set-up (:mod:`focalnav.systems.proximity.avoid`): a vehicle starts at
``proximity-test-room-v1``'s start (-2.5, 0) facing +x with a seeded jitter of its lateral
position and heading, in a seeded room, and has to get past the IR-dark container at the origin.
Each step (50 Hz by default) the ``ppa`` camera (256 x 256) is rendered, the simulated SCAMP-5
computes the 40 on-sensor features (:class:`~focalnav.systems.proximity.features.ProximityFeatures`), and
the vehicle applies the action for one step.

Observation (``observation=``)
    ``"features"``: ndarray (40,) float32, the feature vector (order in
    :mod:`focalnav.systems.proximity.features`; counts and fill rates, all >= 0, bounded by the pixel
    count 65536); ``"image"``: ndarray (256, 256, 1) uint8, the camera's grey image (linear,
    ``255 * irradiance`` clipped); ``"both"``: a dict with both.
Action
    ``vehicle="car"``: ndarray (1,) in [-1, 1], steering as a fraction of the servo limit (+
    left); the throttle follows the paper's manual speed profile
    (:func:`~focalnav.control.reactive.car_speed_profile`). ``vehicle="rover"``: ndarray (2,)
    in [-1, 1]: forward speed as a fraction of ``rover_speed_mps`` and yaw rate as a fraction of
    ``max_yaw_rate`` (+ left).
Reward
    The step's progress along the room, ``x_after - x_before`` (m); ``-collision_penalty`` more
    at a collision.
Termination
    At a collision (``info["collided"]``), or on reaching ``goal_x`` (m; default the end of the
    container zone, 1 m: ``info["passed"]``). Truncation after ``duration_s``.
Info
    ``t_s``, ``x_m``, ``y_m``, ``yaw_rad``, ``ir_m`` (ndarray (3,), the true IR sensors'
    readings left/centre/right, m, which cannot see the IR-dark container), ``collided``,
    ``object_id``, ``passed``, ``episode_seed``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from focalnav.control.reactive import DEFAULT as REACTIVE
from focalnav.control.reactive import car_speed_profile
from focalnav.core.errors import InputError
from focalnav.envs._base import (
    OBSERVATIONS,
    check_choice,
    check_positive,
    clip_action,
    gym,
    image_box,
    spaces,
    unit_box,
)
from focalnav.systems.proximity.avoid import SCENARIO, VEHICLES, ZONE_X, start_pose
from focalnav.systems.proximity.features import ProximityFeatures
from focalnav.systems.proximity.trial import IR_NAMES
from focalnav.world.camera import Camera
from focalnav.world.collision import CollisionChecker
from focalnav.world.render import render
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import component_seed, sensor_rng
from focalnav.world.vehicles import CarCommand, TwistCommand, VehicleState, make_vehicle


class ProximityRoomEnv(gym.Env):
    """See the module docstring.

    Parameters
    ----------
    vehicle : {"car", "rover"}
    observation : {"features", "image", "both"}
    noise : int
        PPA error level 0-3.
    duration_s, rate_hz : float
        Episode length before truncation (s) and step rate (Hz).
    goal_x : float
        x (m) whose reaching ends the episode as passed.
    collision_penalty : float
        Subtracted from the reward at a collision.
    rover_speed_mps, max_yaw_rate : float
        The rover's full-scale forward speed (m/s) and yaw rate (rad/s).
    render_mode : {None, "rgb_array"}
        ``render()`` returns the camera image as (256, 256, 3) uint8.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, *, vehicle: str = "car", observation: str = "features", noise: int = 0,
                 duration_s: float = 6.0, rate_hz: float = 50.0, goal_x: float = ZONE_X[1],
                 collision_penalty: float = 10.0, rover_speed_mps: float = REACTIVE.rover_v_max,
                 max_yaw_rate: float = REACTIVE.max_omega, render_mode: str | None = None) -> None:
        self.vehicle = check_choice("vehicle", vehicle, tuple(VEHICLES))
        self.observation = check_choice("observation", observation, OBSERVATIONS)
        if noise not in (0, 1, 2, 3):
            raise InputError(f"noise must be 0, 1, 2 or 3, got {noise!r}")
        self.noise = int(noise)
        self.duration_s = check_positive("duration_s", duration_s)
        self.rate_hz = check_positive("rate_hz", rate_hz)
        self.goal_x = float(goal_x)
        self.collision_penalty = float(collision_penalty)
        self.rover_speed_mps = check_positive("rover_speed_mps", rover_speed_mps)
        self.max_yaw_rate = check_positive("max_yaw_rate", max_yaw_rate)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._scenario = get_scenario(SCENARIO)
        self._mount = next(m for m in self._scenario.cameras if m.name == "ppa")
        self._camera = Camera(self._mount.width, self._mount.height, self._mount.fov_deg)
        self._max_steps = round(self.duration_s * self.rate_hz)
        h, w = self._mount.height, self._mount.width
        feats = spaces.Box(0.0, float(h * w), shape=(40,), dtype=np.float32)
        img = image_box(h, w, 1)
        self.observation_space = {"features": feats, "image": img,
                                  "both": spaces.Dict({"features": feats, "image": img})}[observation]
        self.action_space = unit_box(1 if self.vehicle == "car" else 2)
        self._pipeline = ProximityFeatures(error=self.noise)
        self._grey: np.ndarray | None = None

    # -- helpers ------------------------------------------------------------------------------
    def _observe(self) -> Any:
        frame = render(self._scene, self._camera, self._state.body2world.compose(self._mount.cam2body))
        self._grey = frame.grey
        out: dict[str, np.ndarray] = {}
        if self.observation in ("features", "both"):
            out["features"] = np.asarray(self._pipeline.step(frame.irradiance).vector,
                                         dtype=np.float32).copy()
        if self.observation in ("image", "both"):
            out["image"] = frame.grey[:, :, None].copy()
        return out if self.observation == "both" else out[self.observation]

    def _info(self, hit: Any) -> dict[str, Any]:
        st = self._state
        ir = np.array([self._sensors[n].read(self._scene, st, self._rngs[n]).distance_m
                       for n in IR_NAMES], dtype=np.float64)
        return {"t_s": float(st.t), "x_m": float(st.position[0]), "y_m": float(st.position[1]),
                "yaw_rad": float(st.yaw), "ir_m": ir, "collided": bool(hit.collided),
                "object_id": int(hit.object_id) if hit.collided else 0,
                "passed": bool(st.position[0] >= self.goal_x), "episode_seed": self._seed}

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._seed = int(self.np_random.integers(0, 2**31 - 1))
        self._scene = self._scenario.scene(self._seed)
        self._veh = make_vehicle(VEHICLES[self.vehicle])
        x0, y0, yaw0 = start_pose(self._seed)
        self._state = self._veh.reset(VehicleState(position=(x0, y0, 0.0), yaw=yaw0),
                                      seed=component_seed(self._seed, 0))
        mounts = {m.name: m for m in self._scenario.sensors}
        self._sensors = {n: make_sensor("ir", sensor2body=mounts[n].sensor2body) for n in IR_NAMES}
        self._rngs = {n: sensor_rng(self._seed, n) for n in IR_NAMES}
        for n, s in self._sensors.items():
            s.reset(self._rngs[n])
        self._checker = CollisionChecker(self._scene, self._veh.footprint)
        self._pipeline.reset(seed=self._seed)
        self._steps = 0
        obs = self._observe()
        return obs, self._info(self._checker.check(self._state))

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = clip_action(self.action_space, action)
        st = self._state
        if self.vehicle == "car":
            cmd: CarCommand | TwistCommand = CarCommand(
                steer=float(a[0]) * self._veh.params.max_steer, speed=car_speed_profile(st.t))
        else:
            cmd = TwistCommand(v=float(a[0]) * self.rover_speed_mps,
                               omega=float(a[1]) * self.max_yaw_rate)
        x_before = float(st.position[0])
        self._state = self._veh.step(cmd, 1.0 / self.rate_hz)
        self._steps += 1
        hit = self._checker.check(self._state)
        obs = self._observe()
        info = self._info(hit)
        reward = info["x_m"] - x_before - (self.collision_penalty if hit.collided else 0.0)
        terminated = bool(hit.collided or info["passed"])
        truncated = bool(not terminated and self._steps >= self._max_steps)
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._grey is None:
            return None
        return np.repeat(self._grey[:, :, None], 3, axis=2)
