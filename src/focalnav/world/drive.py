"""Drive a scenario: its vehicle, sensors and cameras through the fixed-rate loop.

:func:`drive_scenario` wires a :class:`~focalnav.world.scenarios.Scenario` to
:func:`~focalnav.world.sim.simulate`: it builds the vehicle and every mounted sensor, follows
the scripted route with a waypoint controller unless another controller is given, and, when
asked, renders each camera view into the episode's frames.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.world.episode import Episode
from focalnav.world.scenarios import Scenario, get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import CarWaypointController, simulate
from focalnav.world.vehicles import MultirotorWaypointController, VehicleState, make_vehicle


def route_controller(scenario: Scenario, vehicle: Any) -> Callable:
    """The scripted-route controller of a scenario: pure pursuit for cars and the rover, the
    stop-yaw-go waypoint mission for the multirotor."""
    waypoints = np.array(scenario.waypoints, dtype=float)
    if scenario.vehicle == "multirotor":
        return MultirotorWaypointController(waypoints, speed=scenario.speed_mps)
    wheelbase = getattr(vehicle.params, "wheelbase", 0.26)
    return CarWaypointController(waypoints, speed=scenario.speed_mps, loop=scenario.loop_route,
                                 rover=scenario.vehicle == "diff-rover", wheelbase=wheelbase,
                                 lookahead=max(0.6, 2.5 * wheelbase))


def drive_scenario(scenario: str | Scenario, *, seed: int = 0, duration_s: float | None = None,
                   controller: Callable | None = None, frames: bool = False,
                   frame_every: int | None = None, stop_on_collision: bool = True) -> Episode:
    """Run a scenario and record the episode.

    Parameters
    ----------
    scenario : scenario id or Scenario
    seed : int
        Seed of the scene layout and of all noise (vehicle disturbances, sensors).
    duration_s : float, optional
        Default: the scenario's duration.
    controller : callable ``(t, state, readings) -> command``, optional
        Default: :func:`route_controller`.
    frames : bool
        Render every camera view (linear irradiance, float32 (H, W)) into ``episode.frames``.
    frame_every : int, optional
        Loop steps between frames; default: loop rate / camera rate (at least 1).
    """
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    vehicle = make_vehicle(sc.vehicle)
    x, y, z, yaw = sc.start
    state = VehicleState(position=(x, y, z), yaw=yaw)
    sensors = {m.name: make_sensor(m.kind, sensor2body=m.sensor2body, rate_hz=m.rate_hz)
               for m in sc.sensors}
    frame_fn = None
    if frames:
        if not sc.cameras:
            raise InputError(f"scenario {sc.id} has no camera to render")
        from focalnav.world.preview import render_views

        def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
            out: dict[str, np.ndarray] = {}
            for mount in sc.cameras:
                for name, frame in render_views(sc, mount, st.body2world, t, seed=seed).items():
                    out[name] = frame.irradiance
            return out

        if frame_every is None:
            frame_every = max(1, round(sc.rate_hz / min(m.rate_hz for m in sc.cameras)))
    scene = (lambda t: sc.scene(seed, t)) if sc.moving else sc.scene(seed)
    return simulate(scene, vehicle, state,
                    controller or route_controller(sc, vehicle), rate_hz=sc.rate_hz,
                    duration_s=sc.duration_s if duration_s is None else duration_s,
                    sensors=sensors, seed=seed, frame_fn=frame_fn, frame_every=frame_every or 1,
                    stop_on_collision=stop_on_collision, metadata={"scenario": sc.id})
