"""Gymnasium environments: registered ids, ``check_env`` passes, seeded reset/step are
deterministic, reward and termination follow the docs, bad arguments are clear errors."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason='gymnasium is not installed (pip install "focalnav[gym]")')
from gymnasium.utils.env_checker import check_env  # noqa: E402

import focalnav.envs  # noqa: E402,F401  (registers the ids)
from focalnav.core.errors import FocalnavError  # noqa: E402


def _rollout(env, seed: int, actions: list) -> list:
    obs, info = env.reset(seed=seed)
    out = [(obs, info["x_m"])]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info["x_m"]))
        if term or trunc:
            break
    return out


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("kwargs", [{"vehicle": "car"}, {"vehicle": "rover", "observation": "both"}])
def test_proximity_room_passes_check_env(kwargs: dict) -> None:
    env = gymnasium.make("focalnav/ProximityRoom-v1", **kwargs)
    check_env(env.unwrapped)
    space = env.observation_space
    if kwargs.get("observation") == "both":
        assert space["features"].shape == (40,) and space["image"].shape == (256, 256, 1)
    else:
        assert space.shape == (40,) and space.dtype == np.float32
    assert env.action_space.shape == ((1,) if kwargs["vehicle"] == "car" else (2,))
    env.close()


def test_proximity_room_is_seeded_and_rewards_progress() -> None:
    env = gymnasium.make("focalnav/ProximityRoom-v1", vehicle="rover").unwrapped
    actions = [np.array([1.0, 0.0], np.float32)] * 6
    a, b = _rollout(env, 7, actions), _rollout(env, 7, actions)
    assert _same(a, b)
    c = _rollout(env, 8, actions)
    assert a[0][1] != c[0][1] or not _same(a[0][0], c[0][0])  # another seed, another start
    # full speed ahead at 0.74 m/s and 50 Hz: at most 0.0148 m of +x per step (wheel lag: less)
    rewards = [step[1] for step in a[1:]]
    assert all(0.0 < r <= 0.74 / 50 + 1e-9 for r in rewards)
    assert np.isclose(sum(rewards), a[-1][-1] - a[0][1], rtol=0, atol=1e-12)
    feats = a[-1][0]
    assert feats.shape == (40,) and (feats >= 0).all() and feats.any()


def test_driving_into_a_wall_terminates_with_the_penalty() -> None:
    env = gymnasium.make("focalnav/ProximityRoom-v1", vehicle="rover", observation="image",
                         collision_penalty=5.0, duration_s=20.0).unwrapped
    env.reset(seed=1)
    for _ in range(2000):  # drive in a wide left arc: the rover reaches a wall
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.3], np.float32))
        if term or trunc:
            break
    assert term and not trunc and info["collided"] and info["object_id"] > 0
    assert r < -4.0 and obs.shape == (256, 256, 1) and obs.dtype == np.uint8


def test_laser_course_passes_check_env_and_is_seeded() -> None:
    env = gymnasium.make("focalnav/LaserCourse-v1", render_mode="rgb_array")
    check_env(env.unwrapped)
    env = env.unwrapped
    assert env.observation_space.shape == (5,)
    actions = [np.array([1.0, 0.0], np.float32)] * 5
    a, b = _rollout(env, 3, actions), _rollout(env, 3, actions)
    assert _same(a, b)
    assert all(0.0 < step[1] <= 0.5 / 15 + 1e-9 for step in a[1:])
    assert env.render().shape == (240, 320, 3)


def test_bad_arguments() -> None:
    with pytest.raises(FocalnavError, match="vehicle must be one of"):
        gymnasium.make("focalnav/ProximityRoom-v1", vehicle="boat")
    with pytest.raises(FocalnavError, match="observation must be one of"):
        gymnasium.make("focalnav/LaserCourse-v1", observation="lidar")
    env = gymnasium.make("focalnav/ProximityRoom-v1").unwrapped
    env.reset(seed=0)
    with pytest.raises(FocalnavError, match="action must be finite"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(FocalnavError, match="action must be 1 numbers"):
        env.step(np.zeros(3))
