"""The ablation store: one SQLite file (standard library) holding the experiment, its runs and their
per-generation progress. Every write is one transaction; a run becomes `done` only in the transaction
that follows the complete, renamed write of its front file, so a crash leaves either a finished run
with its front or an unfinished one that is run again."""

from __future__ import annotations

import datetime as dt
import json
import sqlite3
from pathlib import Path
from typing import Any

from hybridplan._version import __version__
from hybridplan.errors import InputError

SCHEMA = """
CREATE TABLE IF NOT EXISTS experiment (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    scenario TEXT NOT NULL,
    options TEXT NOT NULL,          -- JSON: arms, runs, seed, pop_size, generations
    hybridplan_version TEXT NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    arm TEXT NOT NULL,
    k INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed')),
    seconds TEXT,                   -- JSON: seconds per stage
    evaluations INTEGER,
    final_hypervolume REAL,
    feasible INTEGER,               -- 1 if the final front holds a feasible path
    front_path TEXT,                -- relative to the ablation folder
    finished TEXT,
    PRIMARY KEY (arm, k)
);
CREATE TABLE IF NOT EXISTS progress (
    arm TEXT NOT NULL,
    k INTEGER NOT NULL,
    generation INTEGER NOT NULL,
    evaluations INTEGER NOT NULL,
    hypervolume REAL NOT NULL,
    feasible INTEGER NOT NULL,
    PRIMARY KEY (arm, k, generation)
);
"""


class Store:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, isolation_level=None)  # transactions are explicit below
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(SCHEMA)

    def close(self) -> None:
        self.db.close()

    def _transaction(self, statements: list[tuple[str, tuple]]) -> None:
        self.db.execute("BEGIN IMMEDIATE")
        try:
            for sql, args in statements:
                self.db.execute(sql, args)
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise

    def open_experiment(self, scenario: str, options: dict[str, Any], force: bool) -> None:
        """Create the experiment, or check that an existing one has the same options."""
        row = self.db.execute("SELECT scenario, options FROM experiment WHERE id = 1").fetchone()
        wanted = json.dumps(options, sort_keys=True)
        if row is not None and (row[0] != scenario or row[1] != wanted):
            if not force:
                raise InputError(f"{self.path}: this folder holds an ablation of {row[0]} with options {row[1]}; "
                                 "use another --out, or --force to discard it and start again")
            self._transaction([("DELETE FROM progress", ()), ("DELETE FROM runs", ()),
                               ("DELETE FROM experiment", ())])
            row = None
        if row is None:
            self._transaction([("INSERT INTO experiment VALUES (1, ?, ?, ?, ?)",
                                (scenario, wanted, __version__, dt.datetime.now().isoformat(timespec="seconds")))])

    def finished(self) -> set[tuple[str, int]]:
        return {(a, k) for a, k in self.db.execute("SELECT arm, k FROM runs WHERE status = 'done'")}

    def mark_running(self, arm: str, k: int, seed: int) -> None:
        self._transaction([
            ("DELETE FROM progress WHERE arm = ? AND k = ?", (arm, k)),
            ("INSERT OR REPLACE INTO runs (arm, k, seed, status) VALUES (?, ?, ?, 'running')", (arm, k, seed)),
        ])

    def mark_failed(self, arm: str, k: int) -> None:
        self._transaction([("UPDATE runs SET status = 'failed' WHERE arm = ? AND k = ?", (arm, k))])

    def record_done(self, arm: str, k: int, seconds: dict, evaluations: int, final_hv: float, feasible: bool,
                    front_path: str, history: list[dict]) -> None:
        statements = [("DELETE FROM progress WHERE arm = ? AND k = ?", (arm, k))]
        statements += [("INSERT INTO progress VALUES (?, ?, ?, ?, ?, ?)",
                        (arm, k, h["generation"], h["evaluations"], h["hypervolume"], h["feasible"]))
                       for h in history]
        statements.append((
            "UPDATE runs SET status = 'done', seconds = ?, evaluations = ?, final_hypervolume = ?, feasible = ?, "
            "front_path = ?, finished = ? WHERE arm = ? AND k = ?",
            (json.dumps(seconds), evaluations, final_hv, int(feasible), front_path,
             dt.datetime.now().isoformat(timespec="seconds"), arm, k)))
        self._transaction(statements)

    def runs(self) -> list[dict]:
        cur = self.db.execute("SELECT arm, k, seed, status, seconds, evaluations, final_hypervolume, feasible, "
                              "front_path FROM runs ORDER BY arm, k")
        cols = [c[0] for c in cur.description]
        return [dict(zip(cols, row)) for row in cur]

    def progress(self, arm: str, k: int) -> list[tuple[int, int, float, int]]:
        return list(self.db.execute("SELECT generation, evaluations, hypervolume, feasible FROM progress "
                                    "WHERE arm = ? AND k = ? ORDER BY generation", (arm, k)))
