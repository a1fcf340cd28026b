"""The session store: one SQLite file (Python's ``sqlite3``), one row per photo.

Why SQLite: a photo's update is one small transaction whatever the session's size (a
JSON session is rewritten whole: 0.89 s a save at 1,000 photos, ``posetrace bench
session``), a crash or a SIGKILL loses only the transactions not yet committed (WAL
journal), and several processes can write one session: each writes only the rows and
the columns it changed, one writer at a time (SQLite's lock; others wait up to
:data:`BUSY_SECONDS`).

Schema (``PRAGMA user_version`` = :data:`SCHEMA_VERSION`; ``meta`` holds
``format = posetrace-session``, ``current`` and the default ``proportions``)::

    photos(id INTEGER PRIMARY KEY, pos REAL, image TEXT, status TEXT, note TEXT,
           has_pose INT, n_constraints INT, n_enabled INT, n_keypoints INT,
           n_sketches INT, rev INT)             -- read whole on open: no JSON in it
    photo_data(id INTEGER PRIMARY KEY, constraints TEXT, pose TEXT)  -- read per photo

``pos`` orders the photos (a move rewrites one row: the new position is between its
neighbours'); ``rev`` counts the row's writes, so a batch result computed from a row
that changed since is not stored over the change (:meth:`SessionStore.update` with
``expect_rev``). The counts are derived from the constraint set on every write, so
``session info`` and the window's list never parse a constraint set. This module reads
and writes rows; what a field must hold is checked by :class:`core.annotate.session.
Session` (errors name the file, the photo and the field).
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from core.errors import SessionError

FORMAT = "posetrace-session"
SCHEMA_VERSION = 1
#: The first 16 bytes of every SQLite file.
SQLITE_HEADER = b"SQLite format 3\x00"
#: How long a writer waits for another process's transaction (seconds).
BUSY_SECONDS = 60.0
#: Source tag of imported keypoints (counted apart for ``session info``).
KEYPOINTS_SOURCE = "keypoints"

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE photos (
    id INTEGER PRIMARY KEY,
    pos REAL NOT NULL,
    image TEXT NOT NULL,
    status TEXT NOT NULL,
    note TEXT NOT NULL,
    has_pose INTEGER NOT NULL,
    n_constraints INTEGER NOT NULL,
    n_enabled INTEGER NOT NULL,
    n_keypoints INTEGER NOT NULL,
    n_sketches INTEGER NOT NULL,
    rev INTEGER NOT NULL
);
CREATE INDEX photos_pos ON photos(pos);
CREATE TABLE photo_data (
    id INTEGER PRIMARY KEY,
    constraints TEXT NOT NULL,
    pose TEXT
);
"""
SUMMARY_COLUMNS = (
    "id", "pos", "image", "status", "note", "has_pose", "n_constraints", "n_enabled",
    "n_keypoints", "n_sketches", "rev",
)  # fmt: skip


def is_store(path: str | os.PathLike) -> bool:
    """Whether ``path`` is an SQLite file (a session store), by its first bytes."""
    try:
        with open(path, "rb") as f:
            return f.read(16) == SQLITE_HEADER
    except OSError:
        return False


def wants_store(path: str | os.PathLike) -> bool:
    """Whether a session saved to ``path`` goes to a store: an existing store, or any
    new name not ending in ``.json`` (JSON stays the small, diffable format)."""
    p = Path(path)
    if p.exists():
        return is_store(p)
    return p.suffix.lower() != ".json"


@dataclass
class Summary:
    """A photo's row in ``photos``: what a list of photos shows, without its data."""

    id: int
    pos: float
    image: str
    status: str
    note: str
    has_pose: bool
    n_constraints: int
    n_enabled: int
    n_keypoints: int
    n_sketches: int
    rev: int


def derived(constraints: dict) -> dict[str, int]:
    """The counts a row keeps beside its constraint set."""
    cons = constraints.get("constraints", []) if isinstance(constraints, dict) else []
    cons = [c for c in cons if isinstance(c, dict)] if isinstance(cons, list) else []
    sketches = constraints.get("sketches") if isinstance(constraints, dict) else None
    return {
        "n_constraints": len(cons),
        "n_enabled": sum(1 for c in cons if c.get("enabled", True)),
        "n_keypoints": sum(1 for c in cons if c.get("source") == KEYPOINTS_SOURCE),
        "n_sketches": len(sketches) if isinstance(sketches, list) else 0,
    }


def _dumps(v: Any) -> str:
    return json.dumps(v, separators=(",", ":"), allow_nan=False)


class SessionStore:
    """An open session file. Use as a context manager or :meth:`close` it."""

    def __init__(self, path: Path, con: sqlite3.Connection) -> None:
        self.path = path
        self.con = con

    # --- opening ----------------------------------------------------------------------
    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        con = sqlite3.connect(str(path), timeout=BUSY_SECONDS, isolation_level=None)
        con.execute("PRAGMA journal_mode=WAL")
        # NORMAL: a commit survives the process being killed (SIGKILL); only a power
        # cut can lose the last commits (WAL stays consistent either way)
        con.execute("PRAGMA synchronous=NORMAL")
        return con

    @classmethod
    def create(cls, path: str | os.PathLike, meta: dict | None = None) -> SessionStore:
        """A new, empty store at ``path`` (which must not exist)."""
        path = Path(os.path.abspath(path))
        if path.exists():
            raise SessionError(f"{path}: exists")
        con = cls._connect(path)
        try:
            with _transaction(con):
                for stmt in _SCHEMA.split(";"):
                    if stmt.strip():
                        con.execute(stmt)
                con.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                m = {"format": FORMAT, "current": 0, "proportions": None} | (meta or {})
                con.executemany(
                    "INSERT INTO meta VALUES (?, ?)", [(k, _dumps(v)) for k, v in m.items()]
                )
        except BaseException:
            con.close()
            raise
        return cls(path, con)

    @classmethod
    def open(cls, path: str | os.PathLike) -> SessionStore:
        """Open a store; :class:`SessionError` naming the file when it is not one this
        posetrace reads."""
        path = Path(os.path.abspath(path))
        if not path.is_file():
            raise SessionError(f"{path}: cannot read: no such file")
        if not is_store(path):
            raise SessionError(f"{path}: not a session store (an SQLite file)")
        try:
            con = cls._connect(path)
            version = con.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise SessionError(f"{path}: damaged session store ({exc})") from None
        st = cls(path, con)
        try:
            if version != SCHEMA_VERSION:
                raise SessionError(
                    f"{path}: schema version {version} (this posetrace reads {SCHEMA_VERSION})"
                )
            fmt = st.meta().get("format")
            if fmt != FORMAT:
                raise SessionError(f"{path}: meta 'format': expected {FORMAT!r}, got {fmt!r}")
        except sqlite3.DatabaseError as exc:
            con.close()
            raise SessionError(f"{path}: damaged session store ({exc})") from None
        except BaseException:
            con.close()
            raise
        return st

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> SessionStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- reading ----------------------------------------------------------------------
    def meta(self) -> dict:
        out = {}
        for k, v in self.con.execute("SELECT key, value FROM meta"):
            try:
                out[k] = json.loads(v)
            except ValueError:
                raise SessionError(f"{self.path}: meta {k!r}: not JSON") from None
        return out

    def count(self) -> int:
        return self.con.execute("SELECT count(*) FROM photos").fetchone()[0]

    def status_counts(self) -> dict[str, int]:
        return dict(self.con.execute("SELECT status, count(*) FROM photos GROUP BY status"))

    def summaries(self) -> list[Summary]:
        """Every photo's row, in order (no constraint set read)."""
        cols = ", ".join(SUMMARY_COLUMNS)
        rows = self.con.execute(f"SELECT {cols} FROM photos ORDER BY pos, id")
        return [Summary(*r) for r in rows]

    def summary_rows(self) -> Iterator[tuple]:
        """:meth:`summaries` as plain tuples (:data:`SUMMARY_COLUMNS`), in order."""
        cols = ", ".join(SUMMARY_COLUMNS)
        return self.con.execute(f"SELECT {cols} FROM photos ORDER BY pos, id")

    def summary(self, key: int) -> Summary | None:
        cols = ", ".join(SUMMARY_COLUMNS)
        r = self.con.execute(f"SELECT {cols} FROM photos WHERE id=?", (key,)).fetchone()
        return None if r is None else Summary(*r)

    def data(self, key: int) -> tuple[Any, Any]:
        """A photo's ``(constraints, pose)`` decoded from JSON (not validated); a
        :class:`SessionError` naming the photo and the field when a column is not JSON."""
        r = self.con.execute(
            "SELECT constraints, pose FROM photo_data WHERE id=?", (key,)
        ).fetchone()
        if r is None:
            raise SessionError(f"photo {key}: no data row")
        out = []
        for name, text in zip(("constraints", "pose"), r, strict=True):
            if text is None:
                out.append(None)
                continue
            try:
                out.append(json.loads(text))
            except (ValueError, TypeError):
                raise SessionError(f"photo {key}.{name}: not JSON") from None
        return out[0], out[1]

    # --- writing ----------------------------------------------------------------------
    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """One transaction: the writes inside are all stored or none (``BEGIN
        IMMEDIATE``: other writers wait for it)."""
        with _transaction(self.con):
            yield self.con

    def insert(self, items: Iterable[dict], pos: Iterable[float]) -> list[int]:
        """Add photos (``SessionItem.to_dict()`` form) at positions ``pos``; their ids.
        Call inside :meth:`transaction`."""
        ids = []
        for d, p in zip(items, pos, strict=True):
            cur = self.con.execute(
                "INSERT INTO photos (pos, image, status, note, has_pose, n_constraints, "
                "n_enabled, n_keypoints, n_sketches, rev) "
                "VALUES (:pos, :image, :status, :note, :has_pose, :n_constraints, "
                ":n_enabled, :n_keypoints, :n_sketches, 0)",
                _summary_fields(d) | {"pos": float(p)},
            )
            key = int(cur.lastrowid)
            self.con.execute(
                "INSERT INTO photo_data (id, constraints, pose) VALUES (?, ?, ?)",
                (key, _dumps(d["constraints"]), _pose_text(d.get("pose"))),
            )
            ids.append(key)
        return ids

    def insert_raw(self, items: Iterable[dict]) -> int:
        """Append photos in one transaction (a builder's bulk path); how many."""
        with self.transaction():
            start = self.con.execute("SELECT coalesce(max(pos), -1) FROM photos").fetchone()[0]
            n = 0
            for chunk in _chunks(items, 1000):
                self.insert(chunk, (start + 1 + n + k for k in range(len(chunk))))
                n += len(chunk)
        return n

    def update(self, key: int, fields: dict, expect_rev: int | None = None) -> int | None:
        """Write ``fields`` (any of image, status, note, pose, constraints, pos) of photo
        ``key``; its new revision, or ``None`` when the photo is gone or (with
        ``expect_rev``) was changed since that revision. Call inside :meth:`transaction`."""
        row = self.con.execute("SELECT rev FROM photos WHERE id=?", (key,)).fetchone()
        if row is None or (expect_rev is not None and row[0] != expect_rev):
            return None
        sets: dict[str, Any] = {}
        for name in ("image", "status", "note"):
            if name in fields:
                sets[name] = fields[name]
        if "pos" in fields:
            sets["pos"] = float(fields["pos"])
        if "pose" in fields:
            sets["has_pose"] = int(fields["pose"] is not None)
        if "constraints" in fields:
            sets |= derived(fields["constraints"])
        rev = row[0] + 1
        sets["rev"] = rev
        self.con.execute(
            f"UPDATE photos SET {', '.join(f'{k}=:{k}' for k in sets)} WHERE id=:id",
            sets | {"id": key},
        )
        data = {}
        if "constraints" in fields:
            data["constraints"] = _dumps(fields["constraints"])
        if "pose" in fields:
            data["pose"] = _pose_text(fields["pose"])
        if data:
            self.con.execute(
                f"UPDATE photo_data SET {', '.join(f'{k}=:{k}' for k in data)} WHERE id=:id",
                data | {"id": key},
            )
        return rev

    def delete(self, keys: Iterable[int]) -> None:
        """Remove photos. Call inside :meth:`transaction`."""
        keys = [(k,) for k in keys]
        self.con.executemany("DELETE FROM photos WHERE id=?", keys)
        self.con.executemany("DELETE FROM photo_data WHERE id=?", keys)

    def set_meta(self, **values: Any) -> None:
        """Call inside :meth:`transaction`."""
        self.con.executemany(
            "INSERT OR REPLACE INTO meta VALUES (?, ?)",
            [(k, _dumps(v)) for k, v in values.items()],
        )

    def renumber(self) -> None:
        """Positions 0, 1, 2, ... in the current order (when moves left no room)."""
        ids = [r[0] for r in self.con.execute("SELECT id FROM photos ORDER BY pos, id")]
        self.con.executemany("UPDATE photos SET pos=? WHERE id=?", list(enumerate(ids)))

    def copy_to(self, path: str | os.PathLike) -> None:
        """A consistent copy of this store at ``path`` (SQLite's online backup)."""
        dst = self._connect(Path(path))
        try:
            self.con.backup(dst)
        finally:
            dst.close()


@contextmanager
def _transaction(con: sqlite3.Connection):
    con.execute("BEGIN IMMEDIATE")
    try:
        yield con
    except BaseException:
        con.execute("ROLLBACK")
        raise
    con.execute("COMMIT")


def _summary_fields(d: dict) -> dict:
    return {
        "image": d["image"],
        "status": d.get("status", "todo"),
        "note": d.get("note", ""),
        "has_pose": int(d.get("pose") is not None),
    } | derived(d["constraints"])


def _pose_text(pose: Any) -> str | None:
    if pose is None:
        return None
    vals = [float(v) for v in pose]
    if not all(math.isfinite(v) for v in vals):
        raise SessionError("pose: must be finite")
    return _dumps(vals)


def _chunks(items: Iterable[dict], n: int) -> Iterator[list[dict]]:
    chunk: list[dict] = []
    for it in items:
        chunk.append(it)
        if len(chunk) == n:
            yield chunk
            chunk = []
    if chunk:
        yield chunk
