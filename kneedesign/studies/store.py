"""Results store of a study: `OUT/results.sqlite` (table `cases`, one row per finished case), the
CSV export and the folder lock.

Rows are committed as they come, one transaction per finished batch (`add_many`), so a run killed at any
moment loses only the cases that had not been stored yet (SQLite transactions are atomic; WAL journal). A row, once written, is
never rewritten, except a row whose failure came from outside the case (``retry_on_resume``: a damaged
or unreadable build, a lost worker): a resumed sweep runs that case again and replaces the row. Only the
coordinating process writes; workers return results.

A store that SQLite cannot read (not a database, truncated, malformed) raises `DamagedStoreError`
(exit 2, one line); `move_aside` renames it (and its WAL files) so a fresh run never deletes it.
"""

from __future__ import annotations

import csv
import datetime as _dt
import fcntl
import io
import math
import os
import sqlite3
import time
from pathlib import Path
from typing import Any, Iterable

from kneedesign.errors import InputFileError, KneedesignError
from kneedesign.fsutil import write_text
from kneedesign.metrics import VALUE_METRICS, upgrade_row
from kneedesign.params import PARAMS

RESULTS_DB = "results.sqlite"
RESULTS_CSV = "results.csv"
STUDY_COPY = "study.toml"
LOCK_FILE = ".sweep.lock"

#: Per-case metrics (kneedesign.metrics registry, numeric and boolean ones), with SQLite types. A store
#: written before a metric existed gets its column on opening; its old rows read NaN / None there.
METRIC_COLUMNS: tuple[tuple[str, str], ...] = tuple((m.name, m.sql_type) for m in VALUE_METRICS)
CASE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("posture", "TEXT"), ("slope_deg", "REAL"), ("friction", "REAL"), ("base_mass_delta_kg", "REAL"),
    ("heading_deg", "REAL"), ("seed", "INTEGER"), ("joint_noise_deg", "REAL"), ("duration_s", "REAL"),
    ("sample_hz", "REAL"), ("settle_s", "REAL"), ("hold_kp_nm_rad", "REAL"),
    ("controller", "TEXT"), ("command", "TEXT"), ("terrain", "TEXT"),  # issue 14; older stores get them empty
)
HEAD_COLUMNS: tuple[tuple[str, str], ...] = (
    ("case_id", "TEXT PRIMARY KEY"), ("design_hash", "TEXT NOT NULL"), ("design_label", "TEXT"),
    ("design_index", "INTEGER"), ("preset", "TEXT"),
)
TAIL_COLUMNS: tuple[tuple[str, str], ...] = (
    ("status", "TEXT NOT NULL"), ("reason", "TEXT"), ("retry_on_resume", "INTEGER"), *METRIC_COLUMNS, ("wall_s", "REAL"), ("finished_at", "TEXT"),
)
BOOL_COLUMNS = {m.name for m in VALUE_METRICS if m.kind == "bool"} | {"knee"}
#: SQL truth of "this stored row is run again on resume". Rows of older kneedesign (retry_on_resume NULL)
#: qualify when their design's build or model failed for another reason than the design's geometry.
RETRY_SQL = ("COALESCE(retry_on_resume, CASE WHEN status = 'error' AND (reason LIKE 'model:%' OR "
             "(reason LIKE 'build failed:%' AND reason NOT LIKE 'build failed: GeometryError%')) "
             "THEN 1 ELSE 0 END) = 1")


class SweepLockError(KneedesignError):
    """Another sweep holds the output folder (exit 2)."""


class DamagedStoreError(InputFileError):
    """OUT/results.sqlite cannot be read as an SQLite database (exit 2)."""

    def __init__(self, path: Path, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{path}: damaged results store ({reason}); `kneedesign sweep STUDY.toml --out "
                         f"{self.path.parent} --no-resume` moves it aside and starts afresh")


def _integrity(con: sqlite3.Connection) -> None:
    """Raise sqlite3.DatabaseError unless SQLite's quick check passes (it reads every page)."""
    res = [r[0] for r in con.execute("PRAGMA quick_check")]
    if res != ["ok"]:
        raise sqlite3.DatabaseError(res[0] if res else "quick_check failed")


def check_store(path: Path) -> None:
    """Raise DamagedStoreError if the store at `path` (which exists) is damaged; reads only."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30.0)
    except sqlite3.DatabaseError as e:
        raise DamagedStoreError(path, str(e)) from None
    try:
        _integrity(con)
        con.execute("SELECT COUNT(*) FROM meta").fetchone()
    except sqlite3.OperationalError as e:
        if "no such table" not in str(e):
            raise DamagedStoreError(path, str(e)) from None
    except sqlite3.DatabaseError as e:
        raise DamagedStoreError(path, str(e)) from None
    finally:
        con.close()


def move_aside(path: Path) -> Path:
    """Rename a damaged store (and its -wal/-shm files) to `<name>.damaged-<UTC time>[-k]`; never deletes."""
    path = Path(path)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    k = 0
    while True:
        aside = path.with_name(f"{path.name}.damaged-{stamp}{f'-{k}' if k else ''}")
        if not any(Path(f"{aside}{s}").exists() or Path(f"{aside}{s}").is_symlink() for s in ("", "-wal", "-shm")):
            break
        k += 1
    for s in ("", "-wal", "-shm"):
        if Path(f"{path}{s}").exists():
            os.rename(f"{path}{s}", f"{aside}{s}")
    return aside


def design_columns() -> tuple[tuple[str, str], ...]:
    """One column per design parameter (`kneedesign params`), typed from the Design field."""
    out = []
    for name, f in PARAMS.items():
        t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "str")
        out.append((name, {"bool": "INTEGER", "int": "INTEGER", "float": "REAL"}.get(t, "TEXT")))
    return tuple(out)


def all_columns() -> tuple[tuple[str, str], ...]:
    return HEAD_COLUMNS + design_columns() + CASE_COLUMNS + TAIL_COLUMNS


def _sql_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None  # SQLite has no NaN; NULL reads back as NaN
    if isinstance(v, bool):
        return int(v)
    if hasattr(v, "item"):  # numpy scalar
        return _sql_value(v.item())
    return v


class ResultStore:
    """The `cases` table of one study folder (plus a `meta` key/value table)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._open()
        except sqlite3.DatabaseError as e:
            if getattr(self, "_db", None) is not None:
                self._db.close()
            raise DamagedStoreError(self.path, str(e)) from None

    def _open(self) -> None:
        self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        _integrity(self._db)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        cols = all_columns()
        self._db.execute(f"CREATE TABLE IF NOT EXISTS cases ({', '.join(f'{n} {t}' for n, t in cols)})")
        self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        have = {r[1] for r in self._db.execute("PRAGMA table_info(cases)")}
        for n, t in cols:  # a newer kneedesign may have more design parameters
            if n not in have:
                self._db.execute(f"ALTER TABLE cases ADD COLUMN {n} {t.replace(' PRIMARY KEY', '').replace(' NOT NULL', '')}")
        self.columns = [r[1] for r in self._db.execute("PRAGMA table_info(cases)")]

    # -- meta ---------------------------------------------------------------------------------
    def meta(self) -> dict[str, str]:
        return dict(self._db.execute("SELECT key, value FROM meta"))

    def set_meta(self, items: dict[str, Any]) -> None:
        with self._db:
            self._db.execute("BEGIN")
            self._db.executemany("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                                 [(k, str(v)) for k, v in items.items()])

    # -- rows ---------------------------------------------------------------------------------
    def finished_ids(self) -> set[str]:
        """Cases that a resumed sweep skips: every stored row but those to retry (`RETRY_SQL`)."""
        return {r[0] for r in self._db.execute(f"SELECT case_id FROM cases WHERE NOT ({RETRY_SQL})")}

    def retry_ids(self) -> set[str]:
        """Stored cases whose failure came from outside the case; a resumed sweep runs them again."""
        return {r[0] for r in self._db.execute(f"SELECT case_id FROM cases WHERE {RETRY_SQL}")}

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM cases").fetchone()[0])

    def add(self, row: dict[str, Any]) -> bool:
        """Insert one finished case and commit; an existing case_id is left untouched (returns False)
        unless its row is one to retry (`RETRY_SQL`), which the new row replaces."""
        return self._insert(row)  # autocommit: one row, one commit

    def add_many(self, rows: Iterable[dict[str, Any]]) -> int:
        """Insert the rows of one batch in one transaction (all or none after a kill, as for `add`, at one
        commit per batch instead of one per row); returns how many were inserted or replaced."""
        n = 0
        with self._db:
            self._db.execute("BEGIN")
            for row in rows:
                n += self._insert(row)
        return n

    def _insert(self, row: dict[str, Any]) -> bool:
        row = dict(row)
        row.setdefault("finished_at", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds"))
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"no such result column(s): {sorted(unknown)}")
        names = list(row)
        sets = ", ".join(f"{n} = excluded.{n}" for n in names if n != "case_id")
        sql = (f"INSERT INTO cases ({', '.join(names)}) VALUES ({', '.join('?' * len(names))}) "
               f"ON CONFLICT(case_id) DO UPDATE SET {sets} WHERE {RETRY_SQL}")
        return self._db.execute(sql, [_sql_value(row[n]) for n in names]).rowcount == 1

    def rows(self) -> list[dict[str, Any]]:
        """Every row, in insertion order, with NULL metrics as NaN and booleans as bool."""
        cur = self._db.execute("SELECT * FROM cases ORDER BY rowid")
        names = [d[0] for d in cur.description]
        metric_names = {n for n, _ in METRIC_COLUMNS} - BOOL_COLUMNS
        out = []
        for r in cur:
            d = dict(zip(names, r))
            for n in metric_names:
                if d.get(n) is None:
                    d[n] = math.nan
            for n in BOOL_COLUMNS:
                if d.get(n) is not None:
                    d[n] = bool(d[n])
            out.append(upgrade_row(d))  # metric renames (engine, issue 14): old rows in today's names
        return out

    def clear(self) -> None:
        with self._db:
            self._db.execute("BEGIN")
            self._db.execute("DELETE FROM cases")
            self._db.execute("DELETE FROM meta")

    def close(self) -> None:
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_csv(rows: Iterable[dict[str, Any]], path: Path, columns: list[str] | None = None) -> None:
    """Write rows to a CSV file atomically (NaN as empty cells)."""
    rows = list(rows)
    columns = columns or (list(rows[0]) if rows else [n for n, _ in all_columns()])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()})
    write_text(path, buf.getvalue())


class OutLock:
    """Exclusive lock on a study folder (``OUT/.sweep.lock``, flock: released when the process dies)."""

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / LOCK_FILE
        self._fd: int | None = None

    def __enter__(self) -> "OutLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise SweepLockError(f"{self.path.parent}: another sweep (pid {holder}) is writing into this folder; "
                                 "wait for it to finish or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        os.set_inheritable(fd, False)
        self._fd = fd
        return self

    def __exit__(self, *exc):
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
