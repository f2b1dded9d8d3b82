"""PX4 ULog reader on the real sample log (pyulog's own test file) and on a ULog written here."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.io import TimeWindow, ulog

pytest.importorskip("pyulog")

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
SAMPLE = REAL / "flightlogs" / "px4-sample.ulg"
needs_sample = pytest.mark.skipif(not SAMPLE.is_file(), reason=f"{SAMPLE} missing (shared real data)")


@needs_sample
def test_sample_counts_and_values_match_pyulog() -> None:
    import pyulog

    log = ulog.UlogFile(SAMPLE)
    att = ulog.read_attitude(log)
    assert len(att) == 6461  # the README's count
    assert len(ulog.read_imu(log)) == 17070
    local = ulog.read_local_position(log)
    assert len(local) == 678
    raw = {d.name: d.data for d in pyulog.ULog(str(SAMPLE)).data_list}
    va = raw["vehicle_attitude"]
    np.testing.assert_array_equal(att.timestamps_s, va["timestamp"] * 1e-6)
    np.testing.assert_array_equal(att.quat_wxyz[:, 0], va["q[0]"])
    np.testing.assert_array_equal(att.quat_wxyz[:, 3], va["q[3]"])
    np.testing.assert_allclose(np.linalg.norm(att.quat_wxyz, axis=1), 1.0, atol=1e-5)
    assert 68.0 < att.timestamps_s[-1] - att.timestamps_s[0] < 70.0  # "69 s of a real flight"
    sc = raw["sensor_combined"]
    imu = ulog.read_imu(log)
    np.testing.assert_array_equal(imu.linear_acceleration_m_s2[:, 2], sc["accelerometer_m_s2[2]"])
    # resting on the ground before take-off: specific force ~ -g along body z (FRD)
    assert abs(np.median(imu.linear_acceleration_m_s2[:100, 2]) + 9.81) < 0.5
    lp = raw["vehicle_local_position"]
    np.testing.assert_array_equal(local.positions_xyz[:, 2], lp["z"])
    dist = ulog.read_distance(log)  # no distance_sensor: the estimator's dist_bottom
    np.testing.assert_array_equal(dist.range_m, lp["dist_bottom"])


@needs_sample
def test_sample_streams_window_and_records() -> None:
    streams = {s.name: s for s in ulog.ulog_streams(SAMPLE)}
    assert streams["vehicle_attitude"].kind == "attitude"
    assert streams["vehicle_attitude"].count == 6461
    assert streams["sensor_combined"].kind == "imu"
    assert 90 < streams["vehicle_attitude"].rate_hz < 100
    full = ulog.read_attitude(SAMPLE)
    part = ulog.read_attitude(SAMPLE, window=TimeWindow(10.0, 20.0, stride=3))
    t_rel = full.timestamps_s - full.timestamps_s[0]
    inside = np.flatnonzero((t_rel >= 10.0) & (t_rel <= 20.0))[::3]
    np.testing.assert_array_equal(part.timestamps_s, full.timestamps_s[inside])
    recs = list(ulog.read_stream(SAMPLE, "vehicle_attitude", TimeWindow(max_count=4)))
    assert len(recs) == 4
    np.testing.assert_array_equal(recs[2].quat_wxyz, full.quat_wxyz[2])
    with pytest.raises(InputError, match="no gps topic"):
        ulog.read_gps(SAMPLE)
    with pytest.raises(InputError, match="not a stream focalnav reads"):
        list(ulog.read_stream(SAMPLE, "cpuload"))


# ------------------------------------------------------------------ a ULog written by hand
# Format: PX4 "ULog file format" (docs.px4.io): 16-byte header, then messages of
# (uint16 size, uint8 type, payload): 'B' flag bits, 'F' format, 'A' add-logged, 'D' data.
_TYPES = {"uint64_t": "Q", "float": "f", "int32_t": "i", "uint8_t": "B", "int8_t": "b", "uint32_t": "I"}


def _msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _write_ulog(path: Path, topics: dict[str, tuple[list[tuple[str, str]], list[tuple]]]) -> None:
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for name, (fields, _) in topics.items():
        fmt = name + ":" + ";".join(f"{t} {n}" for t, n in fields) + ";"
        out += _msg(b"F", fmt.encode())
    for msg_id, name in enumerate(topics):
        out += _msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
    for msg_id, (fields, rows) in enumerate(topics.values()):
        code = "<" + "".join(_TYPES[t] for t, _ in fields)
        for row in rows:
            out += _msg(b"D", struct.pack("<H", msg_id) + struct.pack(code, *row))
    path.write_bytes(bytes(out))


def test_written_log_gps_distance_flow(tmp_path: Path) -> None:
    path = tmp_path / "made.ulg"
    _write_ulog(path, {
        "vehicle_gps_position": ([("uint64_t", "timestamp"), ("int32_t", "lat"), ("int32_t", "lon"),
                                  ("int32_t", "alt"), ("uint8_t", "fix_type")],
                                 [(1_000_000, 473977420, 85455940, 488000, 3),
                                  (1_200_000, 473977430, 85455950, 489000, 3)]),
        "distance_sensor": ([("uint64_t", "timestamp"), ("float", "min_distance"),
                             ("float", "max_distance"), ("float", "current_distance"),
                             ("int8_t", "signal_quality")],
                            [(1_000_000, 0.1, 8.0, 2.5, 100), (1_100_000, 0.1, 8.0, 9.0, 100),
                             (1_150_000, 0.1, 8.0, 2.4, 0)]),
        "optical_flow": ([("uint64_t", "timestamp"), ("float", "pixel_flow_x_integral"),
                          ("float", "pixel_flow_y_integral"), ("float", "gyro_x_rate_integral"),
                          ("float", "gyro_y_rate_integral"), ("float", "gyro_z_rate_integral"),
                          ("float", "ground_distance_m"), ("uint32_t", "integration_timespan"),
                          ("uint8_t", "quality")],
                         [(2_000_000, 0.25, -0.5, 0.01, 0.02, 0.03, 3.0, 20000, 200)]),
    })
    gps = ulog.read_gps(path)
    np.testing.assert_allclose(gps.latitude_deg, [47.397742, 47.397743], atol=1e-9)
    np.testing.assert_allclose(gps.altitude_m, [488.0, 489.0])
    np.testing.assert_array_equal(gps.fix, [3, 3])
    np.testing.assert_allclose(gps.timestamps_s, [1.0, 1.2])
    rng = ulog.read_distance(path)
    np.testing.assert_allclose(rng.range_m, [2.5, 9.0, 2.4])
    np.testing.assert_array_equal(rng.valid, [True, False, False])  # out of limits; quality 0
    flow = ulog.read_optical_flow(path)
    np.testing.assert_allclose(flow.flow_xy_rad, [[0.25, -0.5]])
    np.testing.assert_allclose(flow.integration_s, [0.02])
    np.testing.assert_allclose(flow.distance_m, [3.0])
    kinds = {s.name: s.kind for s in ulog.ulog_streams(path)}
    assert kinds == {"vehicle_gps_position": "gps", "distance_sensor": "range", "optical_flow": "flow"}


def test_bad_files_are_named(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"garbage")
    with pytest.raises(InputError, match=r"bad\.ulg: not a readable ULog"):
        ulog.UlogFile(bad)
    with pytest.raises(InputError, match="no such file"):
        ulog.UlogFile(tmp_path / "missing.ulg")
    with pytest.raises(InputError, match="not a regular file"):
        ulog.UlogFile(tmp_path)
    empty = tmp_path / "empty.ulg"
    _write_ulog(empty, {})
    with pytest.raises(InputError, match="no logged data"):
        ulog.UlogFile(empty)


def test_missing_pyulog_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "pyulog", None)  # import pyulog now raises ImportError
    path = tmp_path / "x.ulg"
    path.write_bytes(b"")
    with pytest.raises(InputError, match=r"needs the optional package 'pyulog' \(pip install \"focalnav\[io\]\"\)"):
        ulog.UlogFile(path)



@needs_sample
def test_open_ulog_parses_an_unchanged_file_once(tmp_path: Path) -> None:
    import os

    copy = tmp_path / "log.ulg"
    copy.write_bytes(SAMPLE.read_bytes())
    first = ulog.open_ulog(copy)
    assert ulog.open_ulog(str(copy)) is first  # the readers called in turn share one parse
    assert ulog.open_ulog(first) is first
    # the same file touched (another modification time) is parsed again
    st = copy.stat()
    os.utime(copy, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    again = ulog.open_ulog(copy)
    assert again is not first and again.topics.keys() == first.topics.keys()
    copy.write_bytes(b"not a log")  # rewritten: refused, not served from the cache
    with pytest.raises(InputError, match=r"log\.ulg"):
        ulog.open_ulog(copy)
