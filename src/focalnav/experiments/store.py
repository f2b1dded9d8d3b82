"""The results store: one SQLite file (``results.sqlite``) per run folder.

Tables
------
``meta``
    ``key -> value`` text pairs; ``format = focalnav-results`` marks a focalnav store and
    ``schema_version`` its layout.
``runs``
    One row per invocation that wrote to the store: focalnav version, profile, command,
    start/finish time (UTC, ISO 8601) and status (``running``, ``finished``, ``interrupted``).
``experiments``
    Title, summary, paper and departures of every experiment the run started, so that a
    report can be rebuilt from the store alone.
``trials``
    One row per finished trial: status ``ok``, ``failed`` (with the error message) or
    ``skipped`` (with the reason: a missing extra or data folder), seed, params (JSON),
    elapsed seconds and finish time.
``results``
    One row per (experiment, trial, metric): value, unit, paper value, note, seed, params
    (JSON), elapsed seconds of the trial and its finish time, and (schema version 2) how the
    paper value compares: paper_kind, paper_high, better, scale, headline (see
    :class:`~focalnav.experiments.registry.Metric`).
``figures``
    Figure files (relative to the run folder) or the error a figure function raised.

Every trial is written in one transaction when it finishes, so an interrupted run keeps every
finished trial and never holds part of one. Result rows are never updated or deleted. Two
things are replaced, each in one transaction: a *failed* trial's record when a resumed run
(``focalnav reproduce --resume``) retries it and it finishes (its error stays in ``log.txt``),
and an experiment's figure list when its figures are drawn again.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sqlite3
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from focalnav.core.errors import FocalnavError
from focalnav.core.output import temp_sibling
from focalnav.experiments.registry import Experiment, Metric, ResultRow, Trial

#: Name of the store file inside a run folder.
STORE_NAME = "results.sqlite"
FORMAT = "focalnav-results"
#: Layout this focalnav writes. Version 2 added how each paper value compares (``results``:
#: paper_kind, paper_high, better, scale, headline) and ``skipped`` trials; version 1 stores
#: are read as they are (the defaults: point values, per run) and migrated when resumed.
SCHEMA_VERSION = 2
READABLE_SCHEMA_VERSIONS = (1, 2)

#: The trials table of the current schema (also what the v1 -> v2 migration rebuilds).
_TRIALS_TABLE = """CREATE TABLE trials (
    experiment_id TEXT NOT NULL,
    trial_key TEXT NOT NULL,
    run_id INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('ok', 'failed', 'skipped')),
    error TEXT,
    seed INTEGER NOT NULL,
    params TEXT NOT NULL,
    elapsed_s REAL NOT NULL,
    finished TEXT NOT NULL,
    PRIMARY KEY (experiment_id, trial_key)
)"""

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (
    run_id INTEGER PRIMARY KEY,
    focalnav_version TEXT NOT NULL,
    profile TEXT NOT NULL,
    command TEXT NOT NULL,
    started TEXT NOT NULL,
    finished TEXT,
    status TEXT NOT NULL
);
CREATE TABLE experiments (
    experiment_id TEXT PRIMARY KEY,
    position INTEGER NOT NULL,
    title TEXT NOT NULL,
    summary TEXT NOT NULL,
    paper TEXT,
    departures TEXT NOT NULL,
    n_trials INTEGER NOT NULL
);
""" + _TRIALS_TABLE + """;
CREATE TABLE results (
    experiment_id TEXT NOT NULL,
    trial_key TEXT NOT NULL,
    metric TEXT NOT NULL,
    value REAL,
    unit TEXT NOT NULL,
    paper REAL,
    note TEXT NOT NULL,
    seed INTEGER NOT NULL,
    params TEXT NOT NULL,
    elapsed_s REAL NOT NULL,
    timestamp TEXT NOT NULL,
    paper_kind TEXT NOT NULL DEFAULT 'point',
    paper_high REAL,
    better TEXT NOT NULL DEFAULT '',
    scale TEXT NOT NULL DEFAULT 'run',
    headline TEXT NOT NULL DEFAULT '',
    PRIMARY KEY (experiment_id, trial_key, metric)
);
CREATE TABLE figures (
    experiment_id TEXT NOT NULL,
    position INTEGER NOT NULL,
    path TEXT,
    error TEXT
);
"""


#: Statements turning a version-1 store into version 2 (run in one transaction): the comparison
#: columns get their defaults, and ``trials`` is rebuilt because its CHECK now allows 'skipped'.
_MIGRATE_1_TO_2 = (
    "ALTER TABLE results ADD COLUMN paper_kind TEXT NOT NULL DEFAULT 'point'",
    "ALTER TABLE results ADD COLUMN paper_high REAL",
    "ALTER TABLE results ADD COLUMN better TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE results ADD COLUMN scale TEXT NOT NULL DEFAULT 'run'",
    "ALTER TABLE results ADD COLUMN headline TEXT NOT NULL DEFAULT ''",
    "ALTER TABLE trials RENAME TO trials_v1",
    _TRIALS_TABLE,
    "INSERT INTO trials SELECT * FROM trials_v1 ORDER BY rowid",
    "DROP TABLE trials_v1",
    "UPDATE meta SET value = '2' WHERE key = 'schema_version'",
)


def utc_now() -> str:
    """Current UTC time as ISO 8601 text with seconds, e.g. ``2025-01-31T12:00:00Z``."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")




@dataclass(frozen=True)
class TrialRecord:
    """One finished trial as stored (status ``"ok"`` or ``"failed"``)."""

    experiment_id: str
    trial_key: str
    status: str
    error: str | None
    seed: int
    params: Mapping[str, Any]
    elapsed_s: float
    finished: str


@dataclass(frozen=True)
class ExperimentRecord:
    """An experiment's description as stored when the run started it."""

    experiment_id: str
    title: str
    summary: str
    paper: str | None
    departures: tuple[str, ...]
    n_trials: int


@dataclass(frozen=True)
class FigureRecord:
    """A figure file (``path``, relative to the run folder) or a figure error."""

    experiment_id: str
    path: str | None
    error: str | None


@dataclass(frozen=True)
class RunRecord:
    """One invocation that wrote to the store."""

    run_id: int
    focalnav_version: str
    profile: str
    command: str
    started: str
    finished: str | None
    status: str


def params_json(params: Mapping[str, Any]) -> str:
    """Trial parameters as the store writes them (sorted keys, no NaN)."""
    return json.dumps(dict(params), sort_keys=True, allow_nan=False)


class ResultStore:
    """A focalnav results store. Make one with :meth:`create` or :meth:`open`.

    The store is used as a context manager or closed with :meth:`close`.
    """

    def __init__(self, conn: sqlite3.Connection, path: Path, *, readonly: bool) -> None:
        self._conn = conn
        self.path = path
        self.readonly = readonly
        self.run_id: int | None = None
        self.schema_version = SCHEMA_VERSION

    # -- opening ---------------------------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path) -> ResultStore:
        """Create a new, empty store at ``path``.

        Raises
        ------
        FocalnavError
            ``path`` already exists (results are never overwritten).
        """
        path = Path(path)
        if path.exists() or path.is_symlink():
            raise FocalnavError(f"{path} already exists; refusing to overwrite stored results")
        # Build the whole schema in a temporary sibling and link it into place only when it is
        # complete: a failure (disk full, Ctrl-C) never leaves an empty or half-made store, and
        # os.link fails if the name was taken meanwhile (sqlite has no exclusive create).
        tmp = temp_sibling(path)
        try:
            conn = sqlite3.connect(tmp, isolation_level=None)
            try:
                conn.executescript("BEGIN;" + _SCHEMA
                                   + f"INSERT INTO meta VALUES ('format', '{FORMAT}');"
                                   + f"INSERT INTO meta VALUES ('schema_version', '{SCHEMA_VERSION}');"
                                   + "COMMIT;")
            finally:
                conn.close()
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise FocalnavError(
                    f"{path} already exists; refusing to overwrite stored results") from None
            except OSError:  # a filesystem without hard links: no exclusive rename there
                if path.exists():
                    raise FocalnavError(
                        f"{path} already exists; refusing to overwrite stored results") from None
                os.replace(tmp, path)
        except sqlite3.Error as exc:
            raise FocalnavError(f"{path}: cannot create the results store ({exc})") from None
        finally:
            for leftover in (tmp, tmp.with_name(tmp.name + "-journal")):
                leftover.unlink(missing_ok=True)
        conn = sqlite3.connect(path, isolation_level=None)
        return cls(conn, path, readonly=False)

    @classmethod
    def open(cls, path: str | Path, *, readonly: bool = True) -> ResultStore:
        """Open an existing store.

        Raises
        ------
        FocalnavError
            The file is missing, not a focalnav store, of an unknown schema version, or corrupt.
        """
        path = Path(path)
        if not path.is_file():
            raise FocalnavError(f"{path}: no results store here (file not found)")
        mode = "ro" if readonly else "rw"
        try:
            conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode={mode}", uri=True,
                                   isolation_level=None)
        except sqlite3.Error as exc:
            raise FocalnavError(f"{path}: cannot open results store ({exc})") from None
        try:
            rows = dict(conn.execute("SELECT key, value FROM meta").fetchall())
            conn.execute("PRAGMA quick_check").fetchall()
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise FocalnavError(
                f"{path}: not a focalnav results store or corrupt ({exc})") from None
        if rows.get("format") != FORMAT:
            conn.close()
            raise FocalnavError(f"{path}: not a focalnav results store")
        version = rows.get("schema_version")
        if version not in {str(v) for v in READABLE_SCHEMA_VERSIONS}:
            conn.close()
            raise FocalnavError(
                f"{path}: results store schema version {version} is not supported (this"
                f" focalnav reads versions {', '.join(map(str, READABLE_SCHEMA_VERSIONS))})")
        store = cls(conn, path, readonly=readonly)
        store.schema_version = int(version)
        if not readonly and store.schema_version < SCHEMA_VERSION:
            store._migrate()
        return store

    def _migrate(self) -> None:
        """Bring a version-1 store opened for writing (a resumed run) to version 2, all or
        nothing; its rows keep their values and read as point values per run."""
        self._write([(sql, [()]) for sql in _MIGRATE_1_TO_2])
        self.schema_version = SCHEMA_VERSION

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- writing ---------------------------------------------------------------------------
    def _write(self, sql_rows: Sequence[tuple[str, Sequence[Sequence[Any]]]]) -> None:
        """Run the statements in one transaction (all or nothing)."""
        if self.readonly:
            raise FocalnavError(f"{self.path}: store is open read-only")
        conn = self._conn
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                for sql, rows in sql_rows:
                    conn.executemany(sql, rows)
                conn.execute("COMMIT")
            except BaseException:
                # SQLite may have rolled back already (a full disk does): a second ROLLBACK
                # would fail with "no transaction is active" and hide the real cause.
                if conn.in_transaction:
                    with contextlib.suppress(sqlite3.Error):
                        conn.execute("ROLLBACK")
                raise
        except sqlite3.IntegrityError as exc:
            raise FocalnavError(f"{self.path}: refusing to overwrite stored results ({exc})") \
                from None
        except sqlite3.Error as exc:
            raise FocalnavError(f"{self.path}: cannot write results ({exc})") from None

    def begin_run(self, *, focalnav_version: str, profile: str, command: str) -> int:
        """Record the start of a run; returns its id (also kept as :attr:`run_id`)."""
        self._write([("INSERT INTO runs (focalnav_version, profile, command, started, status)"
                      " VALUES (?, ?, ?, ?, 'running')",
                      [(focalnav_version, profile, command, utc_now())])])
        self.run_id = int(self._query("SELECT MAX(run_id) FROM runs")[0][0])
        return self.run_id

    def end_run(self, status: str) -> None:
        """Record the end of the current run with ``status`` (``finished``/``interrupted``)."""
        if self.run_id is None:
            raise FocalnavError("end_run() without begin_run()")
        self._write([("UPDATE runs SET finished = ?, status = ? WHERE run_id = ?",
                      [(utc_now(), status, self.run_id)])])

    def set_meta(self, key: str, value: str) -> None:
        """Record ``key -> value`` in the meta table (a new key only; existing ones are kept)."""
        self._write([("INSERT OR IGNORE INTO meta VALUES (?, ?)", [(key, value)])])

    def meta(self) -> dict[str, str]:
        """The meta table as a dict."""
        return {str(k): str(v) for k, v in self._query("SELECT key, value FROM meta")}

    def add_experiment(self, exp: Experiment, n_trials: int) -> None:
        """Record an experiment's description (once per store; a resumed run's repeat is a no-op)."""
        if self._query("SELECT 1 FROM experiments WHERE experiment_id = ?", (exp.id,)):
            return
        pos = self._conn.execute("SELECT COUNT(*) FROM experiments").fetchone()[0]
        self._write([("INSERT INTO experiments VALUES (?, ?, ?, ?, ?, ?, ?)",
                      [(exp.id, pos, exp.title, exp.summary, exp.paper,
                        json.dumps(list(exp.departures)), n_trials)])])

    def record_trial(self, experiment_id: str, trial: Trial, metrics: Sequence[Metric], *,
                     elapsed_s: float, skipped: str | None = None) -> None:
        """Store a finished trial and all its metrics in one transaction, replacing a stored
        *failed* or *skipped* record of the same trial (and a skipped one's partial rows; an
        ``ok`` one is never overwritten). With ``skipped`` (the reason) the trial is stored as
        skipped with the metrics it did compute."""
        params = params_json(trial.params)
        now = utc_now()
        rows = [(experiment_id, trial.key, m.name,
                 None if math.isnan(m.value) else float(m.value), m.unit,
                 None if m.paper is None else float(m.paper), m.note, trial.seed, params,
                 float(elapsed_s), now, m.paper_kind,
                 None if m.paper_high is None else float(m.paper_high), m.better, m.scale,
                 m.headline) for m in metrics]
        status = "ok" if skipped is None else "skipped"
        self._write([
            ("DELETE FROM results WHERE experiment_id = ? AND trial_key = ? AND EXISTS (SELECT 1"
             " FROM trials t WHERE t.experiment_id = results.experiment_id AND t.trial_key ="
             " results.trial_key AND t.status = 'skipped')", [(experiment_id, trial.key)]),
            ("DELETE FROM trials WHERE experiment_id = ? AND trial_key = ?"
             " AND status IN ('failed', 'skipped')", [(experiment_id, trial.key)]),
            ("INSERT INTO trials VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
             [(experiment_id, trial.key, self.run_id or 0, status, skipped, trial.seed, params,
               float(elapsed_s), now)]),
            ("INSERT INTO results (experiment_id, trial_key, metric, value, unit, paper, note,"
             " seed, params, elapsed_s, timestamp, paper_kind, paper_high, better, scale,"
             " headline) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", rows),
        ])

    def record_failure(self, experiment_id: str, trial: Trial, error: str, *,
                       elapsed_s: float) -> None:
        """Store a trial that raised, with its error message (and no metrics); a failed record of
        the same trial from an earlier run is replaced."""
        try:
            params = params_json(trial.params)
        except (TypeError, ValueError):
            params = "{}"
        self._write([("DELETE FROM results WHERE experiment_id = ? AND trial_key = ? AND EXISTS"
                      " (SELECT 1 FROM trials t WHERE t.experiment_id = results.experiment_id AND"
                      " t.trial_key = results.trial_key AND t.status = 'skipped')",
                      [(experiment_id, trial.key)]),
                     ("DELETE FROM trials WHERE experiment_id = ? AND trial_key = ?"
                      " AND status IN ('failed', 'skipped')", [(experiment_id, trial.key)]),
                     ("INSERT INTO trials VALUES (?, ?, ?, 'failed', ?, ?, ?, ?, ?)",
                      [(experiment_id, trial.key, self.run_id or 0, error, int(trial.seed),
                        params, float(elapsed_s), utc_now())])])

    def record_figures(self, experiment_id: str, paths: Sequence[str],
                       error: str | None = None) -> None:
        """Store an experiment's figure paths (relative to the run folder) or its figure error,
        replacing what an earlier drawing of its figures stored."""
        rows: list[tuple[Any, ...]] = [(experiment_id, i, p, None) for i, p in enumerate(paths)]
        if error is not None:
            rows.append((experiment_id, len(rows), None, error))
        self._write([("DELETE FROM figures WHERE experiment_id = ?", [(experiment_id,)]),
                     ("INSERT INTO figures VALUES (?, ?, ?, ?)", rows)])

    # -- reading ---------------------------------------------------------------------------
    def _query(self, sql: str, args: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
        try:
            return self._conn.execute(sql, args).fetchall()
        except sqlite3.DatabaseError as exc:
            raise FocalnavError(f"{self.path}: cannot read results ({exc})") from None

    def rows(self, experiment_id: str | None = None) -> tuple[ResultRow, ...]:
        """Stored metric rows, in the order they were written (optionally of one experiment)."""
        comparison = ("paper_kind, paper_high, better, scale, headline"
                      if self.schema_version >= 2 else "'point', NULL, '', 'run', ''")
        sql = ("SELECT experiment_id, trial_key, metric, value, unit, paper, note, seed, params,"
               f" elapsed_s, timestamp, {comparison} FROM results")
        args: tuple[Any, ...] = ()
        if experiment_id is not None:
            sql += " WHERE experiment_id = ?"
            args = (experiment_id,)
        return tuple(
            ResultRow(e, k, m, math.nan if v is None else float(v), u, p, n, int(s),
                      json.loads(pj), float(el), ts, kind, high, better, scale, headline)
            for e, k, m, v, u, p, n, s, pj, el, ts, kind, high, better, scale, headline
            in self._query(sql + " ORDER BY rowid", args))

    def iter_trials(self, experiment_id: str | None = None) -> Iterator[TrialRecord]:
        sql = ("SELECT experiment_id, trial_key, status, error, seed, params, elapsed_s, finished"
               " FROM trials")
        args: tuple[Any, ...] = ()
        if experiment_id is not None:
            sql += " WHERE experiment_id = ?"
            args = (experiment_id,)
        for e, k, st, err, s, pj, el, fin in self._query(sql + " ORDER BY rowid", args):
            yield TrialRecord(e, k, st, err, int(s), json.loads(pj), float(el), fin)

    def finished_trial_keys(self, experiment_id: str, *, include_failed: bool = False
                            ) -> frozenset[str]:
        """Keys of the trials of ``experiment_id`` already stored (``ok`` ones only by default).

        A resumed run skips these and runs the rest.
        """
        sql = "SELECT trial_key FROM trials WHERE experiment_id = ?"
        if not include_failed:
            sql += " AND status = 'ok'"
        return frozenset(r[0] for r in self._query(sql, (experiment_id,)))

    def trial_params(self, experiment_id: str) -> dict[str, tuple[int, dict[str, Any]]]:
        """``trial_key -> (seed, params)`` of the stored trials of ``experiment_id``."""
        return {k: (int(s), json.loads(pj)) for k, s, pj in self._query(
            "SELECT trial_key, seed, params FROM trials WHERE experiment_id = ?", (experiment_id,))}

    def failed_trials(self, experiment_id: str | None = None) -> tuple[TrialRecord, ...]:
        return tuple(t for t in self.iter_trials(experiment_id) if t.status == "failed")

    def skipped_trials(self, experiment_id: str | None = None) -> tuple[TrialRecord, ...]:
        """Trials stored as skipped (their ``error`` is the reason: what is missing)."""
        return tuple(t for t in self.iter_trials(experiment_id) if t.status == "skipped")

    def experiments(self) -> tuple[ExperimentRecord, ...]:
        """Experiments the store holds, in the order the run started them."""
        return tuple(
            ExperimentRecord(e, t, s, p, tuple(json.loads(d)), int(n))
            for e, t, s, p, d, n in self._query(
                "SELECT experiment_id, title, summary, paper, departures, n_trials"
                " FROM experiments ORDER BY position"))

    def figures(self, experiment_id: str) -> tuple[FigureRecord, ...]:
        return tuple(FigureRecord(experiment_id, p, err) for p, err in self._query(
            "SELECT path, error FROM figures WHERE experiment_id = ? ORDER BY position",
            (experiment_id,)))

    def runs(self) -> tuple[RunRecord, ...]:
        return tuple(RunRecord(int(r), v, p, c, s, f, st) for r, v, p, c, s, f, st in self._query(
            "SELECT run_id, focalnav_version, profile, command, started, finished, status"
            " FROM runs ORDER BY run_id"))
