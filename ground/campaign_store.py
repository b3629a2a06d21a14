"""The campaign store: SQLite in WAL mode, one row per finished run, committed as it finishes.

A campaign is keyed by the hash of its configuration; a run by (campaign id, run index). A rerun
of the same campaign reads which indices are finished and skips them, and ``INSERT OR IGNORE``
makes a run recorded twice (a worker that finished after a restart) a no-op, so a campaign killed
at any point and restarted loses no finished run and duplicates none. WAL lets a reader (plots,
exports) read while the campaign writes.
"""

from __future__ import annotations

import csv
import json
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from flight.errors import InputError

SCHEMA = """
CREATE TABLE IF NOT EXISTS campaigns (
    campaign_id TEXT PRIMARY KEY,
    config_json TEXT NOT NULL,
    created_unix REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    campaign_id TEXT NOT NULL REFERENCES campaigns(campaign_id),
    run_index INTEGER NOT NULL,
    params_json TEXT NOT NULL,
    result_json TEXT NOT NULL,
    wall_s REAL NOT NULL,
    finished_unix REAL NOT NULL,
    PRIMARY KEY (campaign_id, run_index)
);
"""


@dataclass(frozen=True)
class RunRow:
    run_index: int
    params: dict
    result: dict
    wall_s: float


class CampaignStore:
    """One SQLite file holding any number of campaigns."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # isolation_level=None: autocommit; each record() is its own transaction.
            self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")  # durable at each WAL checkpoint
            self._db.executescript(SCHEMA)
        except sqlite3.DatabaseError as err:
            raise InputError(f"--db {self.path}: not a usable SQLite campaign store ({err})") \
                from err

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def journal_mode(self) -> str:
        return self._db.execute("PRAGMA journal_mode").fetchone()[0]

    def ensure_campaign(self, campaign_id: str, config: dict) -> None:
        self._db.execute(
            "INSERT OR IGNORE INTO campaigns VALUES (?, ?, ?)",
            (campaign_id, json.dumps(config, sort_keys=True), time.time()),
        )

    def finished_indices(self, campaign_id: str) -> set[int]:
        rows = self._db.execute("SELECT run_index FROM runs WHERE campaign_id = ?",
                                (campaign_id,))
        return {r[0] for r in rows}

    def record(self, campaign_id: str, run_index: int, params: dict, result: dict,
               wall_s: float) -> bool:
        """Commit one finished run; False if it was already there."""
        cur = self._db.execute(
            "INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?)",
            (campaign_id, run_index, json.dumps(params, sort_keys=True),
             json.dumps(result, sort_keys=True, allow_nan=True), wall_s, time.time()),
        )
        return cur.rowcount == 1

    def runs(self, campaign_id: str) -> list[RunRow]:
        rows = self._db.execute(
            "SELECT run_index, params_json, result_json, wall_s FROM runs "
            "WHERE campaign_id = ? ORDER BY run_index", (campaign_id,))
        return [RunRow(i, json.loads(p), json.loads(r), w) for i, p, r, w in rows]

    def export_csv(self, campaign_id: str, path: str | Path) -> Path:
        """Flat CSV: run_index, wall_s, then every scalar param and result field."""
        rows = [flat_row(r) for r in self.runs(campaign_id)]
        out = Path(path)
        columns = sorted({k for r in rows for k in r}, key=_column_order)
        with out.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        return out

    def export_parquet(self, campaign_id: str, path: str | Path) -> Path:
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = [flat_row(r) for r in self.runs(campaign_id)]
        out = Path(path)
        pq.write_table(pa.Table.from_pylist(rows), out)
        return out


def _column_order(name: str) -> tuple[int, str]:
    return (0 if name == "run_index" else 1 if name == "wall_s" else 2, name)


def flat_row(row: RunRow) -> dict:
    """Scalar fields of a run, params prefixed ``param.`` and results by name."""
    out: dict = {"run_index": row.run_index, "wall_s": row.wall_s}
    out.update(_scalars(row.params, "param."))
    out.update(_scalars(row.result, ""))
    return out


def _scalars(d: dict, prefix: str) -> Iterable[tuple[str, object]]:
    for k, v in d.items():
        if isinstance(v, int | float | str | bool):
            yield f"{prefix}{k}", v
