"""Gymnasium environments of the simulated robots (``pip install "focalnav[gym]"``).

Importing this package registers, when Gymnasium is installed:

``focalnav/ProximityRoom-v1`` (:class:`~focalnav.envs.proximity_room.ProximityRoomEnv`)
    The proximity paper's RC car (steering) or differential rover ((v, omega)) in
    ``proximity-test-room-v1``; observations are the simulated PPA's 40 on-sensor features, the
    camera image, or both; reward is progress along the room (+x, m) without collision.
``focalnav/LaserCourse-v1`` (:class:`~focalnav.envs.laser_course.LaserCourseEnv`)
    The laser paper's tracked robot ((v, omega)) on ``laser-course-v2`` with seeded obstacles on
    its route; observations are the two laser-dot distances from the simulated webcam plus the
    three sonars, the webcam image, or both; reward is distance driven forward without
    collision.

Use::

    import gymnasium
    import focalnav.envs  # registers the ids

    env = gymnasium.make("focalnav/ProximityRoom-v1", vehicle="rover", observation="features")
    obs, info = env.reset(seed=0)

Actions are normalised to [-1, 1] (Gymnasium's recommendation) and scaled to the vehicle's
limits inside. Everything random in an episode (start jitter, scene layout, sensor and chip
noise) comes from the seed given to ``reset``; the same seed and actions give the same episode.
"""

from __future__ import annotations

from focalnav.core.errors import FocalnavError

#: Registered environment ids -> ``module:class`` entry points.
ENV_IDS = {
    "focalnav/ProximityRoom-v1": "focalnav.envs.proximity_room:ProximityRoomEnv",
    "focalnav/LaserCourse-v1": "focalnav.envs.laser_course:LaserCourseEnv",
}


def require_gymnasium():
    """The ``gymnasium`` module, or a :class:`FocalnavError` naming the extra to install."""
    try:
        import gymnasium
    except ImportError:
        raise FocalnavError('the Gymnasium environments need gymnasium: pip install "focalnav[gym]"') \
            from None
    return gymnasium


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (again is a no-op)."""
    gym = require_gymnasium()
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


try:
    register_envs()
except FocalnavError:  # Gymnasium not installed: nothing to register
    pass
