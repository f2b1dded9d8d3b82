from __future__ import annotations

import math
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from focalnav.core.errors import FocalnavError
from focalnav.experiments.registry import Experiment, Metric, Trial
from focalnav.experiments.store import ResultRow, ResultStore


@pytest.fixture
def store(tmp_path: Path) -> ResultStore:
    s = ResultStore.create(tmp_path / "results.sqlite")
    s.begin_run(focalnav_version="0.0", profile="quick", command="test")
    yield s
    s.close()


def test_round_trip(store: ResultStore, fake_factory: Callable[..., Experiment]) -> None:
    store.add_experiment(fake_factory(), 2)
    trial = Trial("t0", {"x": 1, "name": "a"}, seed=5)
    store.record_trial("fake-exp-v1", trial,
                       [Metric("m", 1.5, "s", 1.0, "Table 2"), Metric("nan", math.nan)],
                       elapsed_s=0.25)
    rows = store.rows()
    assert len(rows) == 2
    r = rows[0]
    assert isinstance(r, ResultRow)
    assert (r.experiment_id, r.trial_key, r.metric, r.value, r.unit, r.paper, r.note, r.seed,
            dict(r.params), r.elapsed_s) == ("fake-exp-v1", "t0", "m", 1.5, "s", 1.0, "Table 2",
                                             5, {"x": 1, "name": "a"}, 0.25)
    assert r.gap == 0.5 and r.timestamp.endswith("Z")
    assert math.isnan(rows[1].value) and rows[1].paper is None and rows[1].gap is None
    assert store.finished_trial_keys("fake-exp-v1") == {"t0"}
    [exp] = store.experiments()
    assert exp.departures == ("Not a real experiment.", "Paper value is invented.")
    assert exp.n_trials == 2


def test_create_refuses_existing(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    path.write_bytes(b"precious")
    with pytest.raises(FocalnavError, match="refusing to overwrite"):
        ResultStore.create(path)
    assert path.read_bytes() == b"precious"


def test_duplicate_trial_is_refused_and_original_kept(store: ResultStore) -> None:
    trial = Trial("t0", {}, 0)
    store.record_trial("e-v1", trial, [Metric("m", 1.0)], elapsed_s=0.0)
    with pytest.raises(FocalnavError, match="refusing to overwrite"):
        store.record_trial("e-v1", trial, [Metric("m", 2.0)], elapsed_s=0.0)
    assert [r.value for r in store.rows()] == [1.0]


def test_trial_is_all_or_nothing(store: ResultStore) -> None:
    # two metrics with one name violate the primary key: nothing of the trial may remain
    with pytest.raises(FocalnavError):
        store.record_trial("e-v1", Trial("t0", {}, 0), [Metric("m", 1.0), Metric("m", 2.0)],
                           elapsed_s=0.0)
    assert store.rows() == ()
    assert store.finished_trial_keys("e-v1", include_failed=True) == frozenset()


def test_failed_trials_are_kept_apart(store: ResultStore) -> None:
    store.record_trial("e-v1", Trial("ok", {}, 0), [Metric("m", 1.0)], elapsed_s=0.0)
    store.record_failure("e-v1", Trial("bad", {"x": 1}, 3), "ValueError: boom", elapsed_s=0.1)
    assert store.finished_trial_keys("e-v1") == {"ok"}
    assert store.finished_trial_keys("e-v1", include_failed=True) == {"ok", "bad"}
    [failed] = store.failed_trials()
    assert (failed.trial_key, failed.error, failed.seed) == ("bad", "ValueError: boom", 3)


def test_reopen_read_only(store: ResultStore, tmp_path: Path) -> None:
    store.record_trial("e-v1", Trial("t0", {}, 0), [Metric("m", 1.0)], elapsed_s=0.0)
    store.end_run("finished")
    with ResultStore.open(tmp_path / "results.sqlite") as ro:
        assert len(ro.rows("e-v1")) == 1 and ro.rows("other-v1") == ()
        assert ro.runs()[0].status == "finished"
        with pytest.raises(FocalnavError, match="read-only"):
            ro.record_trial("e-v1", Trial("t1", {}, 0), [Metric("m", 1.0)], elapsed_s=0.0)


def test_open_missing(tmp_path: Path) -> None:
    with pytest.raises(FocalnavError, match=r"nothere\.sqlite"):
        ResultStore.open(tmp_path / "nothere.sqlite")


@pytest.mark.parametrize("content", [b"garbage " * 200, b""])
def test_open_corrupt(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "results.sqlite"
    path.write_bytes(content)
    with pytest.raises(FocalnavError, match=r"results\.sqlite: not a focalnav results store"):
        ResultStore.open(path)
    assert path.read_bytes() == content


def test_open_foreign_sqlite(tmp_path: Path) -> None:
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE meta (key TEXT, value TEXT)")
        conn.execute("INSERT INTO meta VALUES ('format', 'something-else')")
    conn.close()
    with pytest.raises(FocalnavError, match=r"other\.sqlite: not a focalnav results store"):
        ResultStore.open(path)


def test_open_damaged_store(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    s = ResultStore.create(path)
    s.begin_run(focalnav_version="0", profile="quick", command="x")
    for i in range(200):
        s.record_trial("e-v1", Trial(f"t{i}", {"pad": "x" * 200}, 0), [Metric("m", 1.0)],
                       elapsed_s=0.0)
    s.close()
    data = bytearray(path.read_bytes())
    data[4096 + 100: 4096 * 3] = b"\xff" * (4096 * 2 - 100)
    path.write_bytes(bytes(data))
    with pytest.raises(FocalnavError, match=r"results\.sqlite"):
        ResultStore.open(path)


def test_newer_schema_refused(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    ResultStore.create(path).close()
    conn = sqlite3.connect(path)
    with conn:
        conn.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    conn.close()
    with pytest.raises(FocalnavError, match="schema version 99"):
        ResultStore.open(path)


def test_a_failed_write_reports_its_cause_not_the_rollback(tmp_path: Path) -> None:
    """SQLite rolls back by itself on a full disk; the store must not then fail on its own
    ROLLBACK ("no transaction is active") and hide the cause."""

    store = ResultStore.create(tmp_path / "results.sqlite")

    class FullDisk:
        def __init__(self, conn: sqlite3.Connection) -> None:
            self.conn = conn

        def execute(self, *args: object) -> object:
            return self.conn.execute(*args)

        def executemany(self, *args: object) -> object:
            self.conn.execute("ROLLBACK")  # what SQLite does on SQLITE_FULL
            raise sqlite3.OperationalError("database or disk is full")

        @property
        def in_transaction(self) -> bool:
            return self.conn.in_transaction

        def close(self) -> None:
            self.conn.close()

    real = store._conn
    store._conn = FullDisk(real)  # type: ignore[assignment]
    with pytest.raises(FocalnavError, match="disk is full") as info:
        store.record_figures("exp-v1", ["a.png"])
    assert "rollback" not in str(info.value)
    store._conn = real
    store.record_figures("exp-v1", ["a.png"])  # still valid and writable afterwards
    assert [f.path for f in store.figures("exp-v1")] == ["a.png"]
    store.close()
