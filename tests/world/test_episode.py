"""Episode NPZ files: exact round trip, atomic writes, clear errors on bad files."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.world.episode import Episode, load_episode, save_episode


def make_episode(n=20, frames=3):
    rng = np.random.default_rng(0)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return Episode(
        timestamps=np.arange(n) / 50.0, positions_xyz=rng.normal(size=(n, 3)), quat_wxyz=quat,
        readings={"imu.gyro_body": rng.normal(size=(n, 3)), "gps.fresh": rng.random(n) > 0.5,
                  "ir-left.distance_m": np.where(rng.random(n) > 0.2, rng.random(n), np.inf),
                  "count": np.arange(n, dtype=np.int64)},
        truth={"collision.collided": np.zeros(n, bool), "command.steer": np.append(rng.random(n - 1), np.nan)},
        frames={"ppa": rng.random((frames, 8, 6)).astype(np.float32),
                "rgb": rng.integers(0, 255, (frames, 8, 6, 3), dtype=np.uint8)},
        frame_timestamps=np.arange(frames) / 10.0,
        metadata={"scenario": "test-v1", "seed": 3, "rate_hz": 50.0, "nested": {"a": [1, 2]}})


@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_exact(tmp_path, compress):
    ep = make_episode()
    path = save_episode(tmp_path / "ep.npz", ep, compress=compress)
    back = load_episode(path)
    assert back.equals(ep) and ep.equals(back)
    for group in ("readings", "truth", "frames"):
        for key, arr in getattr(ep, group).items():
            got = getattr(back, group)[key]
            assert got.dtype == arr.dtype and got.shape == arr.shape
            np.testing.assert_array_equal(got, arr)
    assert dict(back.metadata) == dict(ep.metadata)
    assert back.sensor("imu")["gyro_body"].shape == (20, 3)
    assert np.array_equal(back.sensor("count")[""], np.arange(20))
    assert [p.name for p in tmp_path.iterdir()] == ["ep.npz"]  # no temporary file left
    with np.load(path, allow_pickle=False) as npz:  # readable without pickle
        assert "metadata_json" in npz.files


def test_overwrite_is_atomic_and_equality_detects_changes(tmp_path):
    ep = make_episode()
    path = tmp_path / "ep.npz"
    save_episode(path, ep)
    other = make_episode(n=10, frames=1)
    save_episode(path, other)
    assert load_episode(path).equals(other)
    assert not other.equals(ep)
    changed = Episode(ep.timestamps, ep.positions_xyz + 1e-15, ep.quat_wxyz, ep.readings, ep.truth,
                      ep.frames, ep.frame_timestamps, ep.metadata)
    assert not changed.equals(ep)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(InputError, match=r"not found.*nope\.npz"):
        load_episode(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip file")
    with pytest.raises(InputError, match=r"bad\.npz"):
        load_episode(bad)
    path = save_episode(tmp_path / "ep.npz", make_episode())
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(InputError, match=r"truncated\.npz"):
        load_episode(truncated)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(InputError, match=r"foreign\.npz"):
        load_episode(foreign)
    # a pickled object array inside is refused, not unpickled
    pickled = tmp_path / "pickled.npz"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(pickled, "w") as dst:
        for item in src.namelist():
            dst.writestr(item, src.read(item))
        import io
        buf = io.BytesIO()
        np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        dst.writestr("readings/evil.npy", buf.getvalue())
    with pytest.raises(InputError, match=r"pickled\.npz"):
        load_episode(pickled)
    # wrong format version
    meta_bad = tmp_path / "v99.npz"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(meta_bad, "w") as dst:
        for item in src.namelist():
            if item != "metadata_json.npy":
                dst.writestr(item, src.read(item))
        buf = io.BytesIO()
        np.save(buf, np.array(json.dumps({"format": "focalnav-episode", "format_version": 99})))
        dst.writestr("metadata_json.npy", buf.getvalue())
    with pytest.raises(InputError, match="version"):
        load_episode(meta_bad)
    with pytest.raises(InputError, match="folder"):
        save_episode(tmp_path / "no" / "such" / "ep.npz", make_episode())


def test_episode_validation():
    ep = make_episode()
    with pytest.raises(InputError, match="positions_xyz"):
        Episode(ep.timestamps, ep.positions_xyz[:-1], ep.quat_wxyz)
    with pytest.raises(InputError, match="leading axis"):
        Episode(ep.timestamps, ep.positions_xyz, ep.quat_wxyz, readings={"x": np.zeros(3)})
    with pytest.raises(InputError, match="frames"):
        Episode(ep.timestamps, ep.positions_xyz, ep.quat_wxyz, frames={"cam": np.zeros((2, 4, 4))})
    with pytest.raises(InputError, match="JSON"):
        Episode(ep.timestamps, ep.positions_xyz, ep.quat_wxyz, metadata={"f": object()})
    with pytest.raises(InputError, match="object arrays"):
        Episode(ep.timestamps, ep.positions_xyz, ep.quat_wxyz, readings={"x": np.array([None] * 20)})
    with pytest.raises(InputError, match="keys"):
        Episode(ep.timestamps, ep.positions_xyz, ep.quat_wxyz, truth={"a/b": np.zeros(20)})
    with pytest.raises(InputError, match="no readings"):
        ep.sensor("lidar")
    assert not ep.timestamps.flags.writeable
