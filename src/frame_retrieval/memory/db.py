"""The scene memory on a database engine: SQLite (a file, standard library) or PostgreSQL (a server, psycopg 3).

One store API over both engines, chosen by the location (:func:`open_store`, :func:`create_store`):

- ``postgresql://user@host:port/dbname[?schema=NAME]`` (or ``postgres://``): a PostgreSQL database; ``schema``
  (default ``public``) lets several memories share one database. Needs the ``postgres`` extra (psycopg 3).
- a path to a file (``memory.db``, ``*.sqlite``, ``*.sqlite3``, or any existing SQLite file), or a folder holding
  ``memory.db``: an SQLite database in WAL mode.
- a folder holding ``memory.json``: the JSON + safetensors folder (:class:`~frame_retrieval.memory.store.MemoryStore`),
  kept as the portable, diffable export format.

:class:`DbStore` has the methods of :class:`~frame_retrieval.memory.store.MemoryStore` (``scene_ids``, ``load``,
``save``, ``save_many``, ``remove``, ``iter_scenes``, ``meta``, ``set_meta``, ``content_hash``, ``n_objects``,
``len``/``in``) so callers can move over, plus what a database gives: every save, replace, remove, meta change and
score-cache update is **one transaction** (all or nothing, also when the process is killed); several processes may
write one memory at once (writers are serialised by a lock on the memory row; SQLite readers never block, PostgreSQL
readers read one snapshot); a **version counter** per memory and per scene lets an in-process reader notice changes
(:meth:`DbStore.version`, :meth:`DbStore.scene_version`). Scene ids are keys, never paths.

Score caches (arrays ``cache.<probe hash>``) are stored as one row per object per probe set, the scores as a float32
vector, so adding, changing or removing objects touches only their rows (:meth:`DbStore.update_cache`,
:meth:`DbStore.add_objects`, :meth:`DbStore.remove_objects`). The schema, its version table and the migrations are
documented in ``docs/formats.md`` ("Scene memory on a database").

Everything a scene holds is validated on save with the folder store's rules (same errors); a loaded scene is checked
for structure, shapes and dtypes; :meth:`DbStore.check` recomputes every stored digest. No pickle anywhere.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import sqlite3
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

import numpy as np

from frame_retrieval._wording import fix
from frame_retrieval.memory.model import Edge, ObjectNode, Room, Scene
from frame_retrieval.memory.store import (
    CACHE_META_KEY,
    CACHE_PREFIX,
    INDEX_NAME,
    MEMORY_FORMAT,
    MEMORY_VERSION,
    SCENE_FORMAT,
    SCENE_VERSION,
    MemoryFormatError,
    MemoryStore,
    _content_hash,
    _fail,
    _jsonable,
    _prepare,
    _validate_scene_doc,
)

logger = logging.getLogger(__name__)

#: The schema version this build writes and reads (``schema_version`` table; see :data:`MIGRATIONS`).
SCHEMA_VERSION = 2
#: The file name of the SQLite memory inside a folder (``create_store(folder)`` / ``open_store(folder)``).
DB_NAME = "memory.db"
SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")
_SQLITE_MAGIC = b"SQLite format 3\x00"
_SCHEMA_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,62}$")
#: Seconds a writer waits for another writer's transaction before giving up (SQLite busy timeout, PostgreSQL lock).
LOCK_TIMEOUT_S = 60.0

# ------------------------------------------------------------------------------------------------------- schema
# ``{blob}`` is BLOB on SQLite and BYTEA on PostgreSQL; ``{real}`` is REAL / DOUBLE PRECISION. JSON is stored as
# canonical text (sorted keys), so both engines give back exactly what was saved.
_SCHEMA_V1 = [
    """CREATE TABLE memory (
        id INTEGER PRIMARY KEY CHECK (id = 1),
        format TEXT NOT NULL,
        meta TEXT NOT NULL,
        version BIGINT NOT NULL
    )""",
    """CREATE TABLE scenes (
        scene_id TEXT PRIMARY KEY,
        position BIGINT NOT NULL,
        n_objects BIGINT NOT NULL,
        meta TEXT NOT NULL,
        version BIGINT NOT NULL,
        content_sha256 TEXT NOT NULL,
        full_sha256 TEXT NOT NULL
    )""",
    "CREATE INDEX scenes_position ON scenes (position)",
    """CREATE TABLE objects (
        scene_id TEXT NOT NULL REFERENCES scenes (scene_id) ON DELETE CASCADE,
        row_index BIGINT NOT NULL,
        object_id TEXT NOT NULL,
        asset_id TEXT NOT NULL,
        category TEXT NOT NULL,
        labels TEXT NOT NULL,
        cx {real} NOT NULL, cy {real} NOT NULL, cz {real} NOT NULL,
        sx {real} NOT NULL, sy {real} NOT NULL, sz {real} NOT NULL,
        room TEXT,
        caption TEXT NOT NULL,
        short_caption TEXT NOT NULL,
        extra TEXT NOT NULL,
        PRIMARY KEY (scene_id, row_index),
        UNIQUE (scene_id, object_id)
    )""",
    """CREATE TABLE rooms (
        scene_id TEXT NOT NULL REFERENCES scenes (scene_id) ON DELETE CASCADE,
        position BIGINT NOT NULL,
        room_id TEXT NOT NULL,
        room_type TEXT NOT NULL,
        PRIMARY KEY (scene_id, position)
    )""",
    """CREATE TABLE edges (
        scene_id TEXT NOT NULL REFERENCES scenes (scene_id) ON DELETE CASCADE,
        position BIGINT NOT NULL,
        subject TEXT NOT NULL,
        relation TEXT NOT NULL,
        object TEXT NOT NULL,
        PRIMARY KEY (scene_id, position)
    )""",
    """CREATE TABLE arrays (
        scene_id TEXT NOT NULL REFERENCES scenes (scene_id) ON DELETE CASCADE,
        name TEXT NOT NULL,
        dtype TEXT NOT NULL,
        n_rows BIGINT NOT NULL,
        n_cols BIGINT NOT NULL,
        layout TEXT NOT NULL CHECK (layout IN ('blob', 'rows')),
        data {blob},
        PRIMARY KEY (scene_id, name)
    )""",
    """CREATE TABLE score_rows (
        scene_id TEXT NOT NULL,
        name TEXT NOT NULL,
        object_id TEXT NOT NULL,
        scores {blob} NOT NULL,
        PRIMARY KEY (scene_id, name, object_id),
        FOREIGN KEY (scene_id, name) REFERENCES arrays (scene_id, name) ON DELETE CASCADE
    )""",
]



def _v2_score_vectors(store: DbStore, cur: Any) -> None:
    """Schema 2: on PostgreSQL every score row also as a ``real[]`` (``score_rows.vec``), so that a cross-scene
    search ranks inside the server (:meth:`DbStore.rank_sql`); existing rows are converted. SQLite: nothing."""
    if store.engine != "postgresql":
        return
    cur.execute("ALTER TABLE score_rows ADD COLUMN vec real[]")
    rows = cur.execute("SELECT scene_id, name, object_id, scores FROM score_rows").fetchall()
    if rows:
        cur.executemany(
            "UPDATE score_rows SET vec = %s::real[] WHERE scene_id = %s AND name = %s AND object_id = %s",
            [(np.frombuffer(bytes(b), dtype="<f4").tolist(), sid, name, oid) for sid, name, oid, b in rows],
        )
    cur.execute("ALTER TABLE score_rows ALTER COLUMN vec SET NOT NULL")


#: A migration step: an SQL statement (``{blob}``/``{real}`` filled in per engine) or a function of the store and
#: the open cursor (for steps that differ by engine or convert data).
MigrationStep = str | Callable[["DbStore", Any], None]

#: Schema migrations, in order: (version, description, steps). Opening a memory applies the missing ones in one
#: transaction and records each in ``schema_version``; a memory newer than this build is refused.
MIGRATIONS: list[tuple[int, str, list[MigrationStep]]] = [
    (1, "scenes, objects, rooms, edges, arrays (float32 blobs), score caches (one float32 row per object)",
     list(_SCHEMA_V1)),
    (2, "PostgreSQL: score rows also as real[] (score_rows.vec) for ranking in SQL", [_v2_score_vectors]),
]


def memory_content_hash(meta: Mapping[str, Any], per_scene: Mapping[str, str]) -> str:
    """The memory content hash from the memory meta and ``scene_id -> scene hash``: the same formula as
    :meth:`MemoryStore.content_hash`, so a folder and a database holding the same content give the same value."""
    body = {"format": MEMORY_FORMAT, "version": MEMORY_VERSION, "meta": meta, "scenes": sorted(per_scene.items())}
    return hashlib.sha256(json.dumps(body, sort_keys=True, ensure_ascii=False).encode("utf-8")).hexdigest()


def _canon(value: Any) -> str:
    return json.dumps(value, sort_keys=True, ensure_ascii=False, allow_nan=False, separators=(",", ":"))


class MemoryExistsError(MemoryFormatError):
    """:meth:`DbStore.create` found a memory at the location already."""


class MemoryBusyError(MemoryFormatError):
    """Another writer held the memory's write lock for longer than :data:`LOCK_TIMEOUT_S`; nothing was written."""


def _is_lock_error(e: BaseException) -> bool:
    """SQLite's "database is locked" (busy timeout spent) or PostgreSQL's lock_timeout (SQLSTATE 55P03)."""
    if isinstance(e, sqlite3.OperationalError):
        return "locked" in str(e) or "busy" in str(e)
    return getattr(e, "sqlstate", None) == "55P03"


# ------------------------------------------------------------------------------------------------------- engines
class _Engine:
    """What differs between SQLite and PostgreSQL: connecting, parameter style, blobs, locking, vacuum."""

    name = "?"
    real = "REAL"
    blob = "BLOB"

    def connect(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def sql(self, text: str) -> str:
        return text

    def begin_write(self, conn: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def begin_read(self, conn: Any) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def has_table(self, conn: Any, table: str) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_bytes(self, value: Any) -> bytes:
        return bytes(value)

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError


class _SQLite(_Engine):
    name = "sqlite"

    def __init__(self, path: Path) -> None:
        self.path = path

    def connect(self) -> sqlite3.Connection:
        conn = sqlite3.connect(str(self.path), timeout=LOCK_TIMEOUT_S, isolation_level=None, check_same_thread=False)
        conn.execute(f"PRAGMA busy_timeout = {int(LOCK_TIMEOUT_S * 1000)}")
        mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if str(mode).lower() != "wal":
            raise _fail(
                str(self.path), "", f"SQLite could not switch to WAL mode (journal_mode is {mode!r})",
                "put the memory on a local file system that supports shared memory (not a network share)",
            )
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("PRAGMA foreign_keys = ON")
        return conn

    def begin_write(self, conn: Any) -> None:
        conn.execute("BEGIN IMMEDIATE")  # takes the write lock now: writers queue, readers go on (WAL)

    def begin_read(self, conn: Any) -> None:
        conn.execute("BEGIN")  # a read transaction: one snapshot for all the SELECTs that follow

    def has_table(self, conn: Any, table: str) -> bool:
        row = conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (table,)).fetchone()
        return row is not None

    def describe(self) -> str:
        return str(self.path)


class _Postgres(_Engine):
    name = "postgresql"
    real = "DOUBLE PRECISION"
    blob = "BYTEA"

    def __init__(self, url: str) -> None:
        parts = urlsplit(url)
        query = parse_qsl(parts.query, keep_blank_values=True)
        schema = "public"
        rest = []
        for k, v in query:
            if k == "schema":
                schema = v
            else:
                rest.append((k, v))
        if not _SCHEMA_RE.match(schema):
            raise _fail(
                url, "schema", f"{schema!r} is not a plain schema name",
                "use letters, digits and '_' (starting with a letter or '_'), at most 63 characters",
            )
        self.schema = schema
        self.url = url
        self.conninfo = urlunsplit((parts.scheme, parts.netloc, parts.path, urlencode(rest), parts.fragment))

    def connect(self) -> Any:
        from frame_retrieval._deps import require

        psycopg = require("psycopg", "postgres", "a scene memory on PostgreSQL")
        try:
            conn = psycopg.connect(self.conninfo, autocommit=True, connect_timeout=10)
        except psycopg.OperationalError as e:
            raise MemoryFormatError(
                f"{self.describe()}: cannot connect to PostgreSQL ({str(e).strip().splitlines()[0]}). Fix: check "
                "that the server runs and the URL names a host, port, user and database that exist "
                "(postgresql://USER@HOST:PORT/DBNAME)"
            ) from None
        conn.execute(f'SET lock_timeout = {int(LOCK_TIMEOUT_S * 1000)}')
        conn.execute(f'SET search_path TO "{self.schema}"')
        return conn

    def sql(self, text: str) -> str:
        return text.replace("?", "%s")

    def begin_write(self, conn: Any) -> None:
        conn.execute("BEGIN ISOLATION LEVEL READ COMMITTED")

    def begin_read(self, conn: Any) -> None:
        conn.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")  # one snapshot for every SELECT

    def has_table(self, conn: Any, table: str) -> bool:
        row = conn.execute(
            "SELECT 1 FROM information_schema.tables WHERE table_schema = %s AND table_name = %s", (self.schema, table)
        ).fetchone()
        return row is not None

    def describe(self) -> str:
        parts = urlsplit(self.url)
        host = parts.hostname or "localhost"
        port = f":{parts.port}" if parts.port else ""
        user = f"{parts.username}@" if parts.username else ""
        return f"postgresql://{user}{host}{port}{parts.path}" + (f" (schema {self.schema})" if self.schema != "public" else "")


def is_postgres_location(location: str | os.PathLike[str]) -> bool:
    """True for a ``postgresql://`` / ``postgres://`` URL."""
    return isinstance(location, str) and location.startswith(("postgresql://", "postgres://"))


def _is_sqlite_file(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            return f.read(16) == _SQLITE_MAGIC
    except OSError:
        return False


# ------------------------------------------------------------------------------------------------------- the store
class DbStore:
    """A scene memory in SQLite or PostgreSQL with the :class:`MemoryStore` API (see the module docstring).

    Open with :meth:`open` / :func:`open_store`, make a new one with :meth:`create` / :func:`create_store`. One
    connection per store object: open one store per process and per thread (a store is not shared across ``fork``
    or used by two threads at once). Use it as a context manager, or call :meth:`close`. :class:`SceneReader` keeps
    scenes in RAM and reloads one only when its version moved.
    """

    def __init__(self, engine: _Engine) -> None:
        self._engine = engine
        self._conn = engine.connect()
        self.location = engine.describe()

    # construction ---------------------------------------------------------------------------------------------
    @staticmethod
    def _engine_for(location: str | os.PathLike[str], *, creating: bool) -> _Engine:
        if is_postgres_location(location):
            return _Postgres(str(location))
        path = Path(location)
        if path.is_dir():
            path = path / DB_NAME
        elif not creating and path.exists() and not _is_sqlite_file(path):
            raise _fail(
                str(path), "", "is not an SQLite database (and not a memory folder)",
                "point at a memory: an SQLite file, a folder holding memory.db or memory.json, or a postgresql:// URL",
            )
        elif creating and not path.exists() and path.suffix not in SQLITE_SUFFIXES:
            path = path / DB_NAME
        return _SQLite(path)

    @classmethod
    def open(cls, location: str | os.PathLike[str]) -> DbStore:
        """Open an existing database memory (applies pending schema migrations)."""
        engine = cls._engine_for(location, creating=False)
        if isinstance(engine, _SQLite) and not engine.path.exists():
            raise _fail(
                str(engine.path), "", "no memory here: the file does not exist",
                fix(
                    f"check the path, or create one with create_store({str(location)!r})",
                    "check the path; make a memory with `frame memory import FOLDER DEST` or export one",
                ),
            )
        store = cls(engine)
        try:
            store._migrate(create=False)
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def create(
        cls,
        location: str | os.PathLike[str],
        meta: Mapping[str, Any] | None = None,
        scenes: Iterable[Scene] | None = None,
        progress: bool = False,
    ) -> DbStore:
        """Create a database memory at ``location``: the schema tables, the memory row and (optionally) ``scenes``,
        in **one** transaction, so a failed or killed creation leaves no memory behind.

        Raises:
            MemoryExistsError: a memory already exists there.
            MemoryFormatError: a scene breaks the format (nothing is created then).
        """
        engine = cls._engine_for(location, creating=True)
        meta_doc = _jsonable(dict(meta or {}), engine.describe(), "meta")
        if isinstance(engine, _SQLite) and not engine.path.exists():
            return cls._create_sqlite_file(engine.path, meta_doc, scenes, progress)
        store = cls(engine)
        try:
            store._migrate(create=True, meta=meta_doc, scenes=scenes, progress=progress)
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def _create_sqlite_file(
        cls, path: Path, meta_doc: dict[str, Any], scenes: Iterable[Scene] | None, progress: bool
    ) -> DbStore:
        """Build a new SQLite memory in a temporary file beside ``path`` and link it into place when complete.

        Readers never see a half-built memory, a killed creation leaves only a ``.memory.db.*.creating`` file (no
        memory), and ``os.link`` never replaces: of two processes creating one memory at once, the second gets
        :class:`MemoryExistsError` and the first's memory is kept whole."""
        import tempfile

        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".creating", dir=path.parent)
        os.close(fd)
        tmp = Path(name)
        try:
            store = cls(_SQLite(tmp))
            try:
                store._migrate(create=True, meta=meta_doc, scenes=scenes, progress=progress)
                store._conn.execute("PRAGMA journal_mode = DELETE")  # fold the WAL in: one self-contained file
            finally:
                store.close()
            os.chmod(tmp, 0o666 & ~_umask())
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise MemoryExistsError(
                    f"{path}: a memory already exists here (another process created it first). Fix: "
                    + fix("open it with open_store(location), or choose another location",
                          "pass --append to add to it, --force to replace it, or choose another destination")
                ) from None
            except OSError:  # a file system without hard links: a rename (not atomic against a racing creator)
                if path.exists():
                    raise MemoryExistsError(f"{path}: a memory already exists here") from None
                os.replace(tmp, path)
        finally:
            for leftover in (tmp, Path(f"{tmp}-wal"), Path(f"{tmp}-shm"), Path(f"{tmp}-journal")):
                with suppress(OSError):
                    leftover.unlink()
        return cls.open(path)

    def _migrate(
        self,
        *,
        create: bool,
        meta: dict[str, Any] | None = None,
        scenes: Iterable[Scene] | None = None,
        progress: bool = False,
    ) -> None:
        eng, conn = self._engine, self._conn
        with self._write() as cur:
            if isinstance(eng, _Postgres):
                # creators and migrators of one schema take turns (SQLite: BEGIN IMMEDIATE already serialises)
                cur.execute("SELECT pg_advisory_xact_lock(hashtext(%s))", (f"frame-memory:{eng.schema}",))
                if create:
                    cur.execute(f'CREATE SCHEMA IF NOT EXISTS "{eng.schema}"')
            has = eng.has_table(conn, "schema_version")
            if not has and not create:
                raise _fail(
                    self.location, "", "holds no FRAME memory (no schema_version table)",
                    "point at a memory made by create_store / `frame memory import`",
                )
            if has and create:
                raise MemoryExistsError(
                    f"{self.location}: a memory already exists here. Fix: "
                    + fix(
                        "open it with open_store(location), or choose another location",
                        "choose another destination, or pass --force to replace it (--append to add to it)",
                    )
                )
            if not has:
                cur.execute(eng.sql(
                    "CREATE TABLE schema_version (version INTEGER PRIMARY KEY, description TEXT NOT NULL, "
                    "applied_at TEXT NOT NULL)"
                ))
                current = 0
            else:
                current = int(cur.execute("SELECT COALESCE(MAX(version), 0) FROM schema_version").fetchone()[0])
            if current > SCHEMA_VERSION:
                raise _fail(
                    self.location, "schema_version", f"is {current}; this build reads schema version {SCHEMA_VERSION}",
                    "upgrade frame-retrieval to open this memory",
                )
            for version, description, statements in MIGRATIONS:
                if version <= current:
                    continue
                for stmt in statements:
                    if callable(stmt):
                        stmt(self, cur)
                    else:
                        cur.execute(stmt.format(blob=eng.blob, real=eng.real))
                cur.execute(
                    eng.sql("INSERT INTO schema_version (version, description, applied_at) VALUES (?, ?, ?)"),
                    (version, description, time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())),
                )
                logger.info("%s: applied schema migration %d (%s)", self.location, version, description)
            # schema 2 keeps PostgreSQL score rows also as real[] (what this connection writes from now on)
            self._pg_vectors = isinstance(eng, _Postgres) and max([current, *(v for v, _, _ in MIGRATIONS)]) >= 2
            if create:
                cur.execute(
                    eng.sql("INSERT INTO memory (id, format, meta, version) VALUES (1, ?, ?, 0)"),
                    (MEMORY_FORMAT, _canon(meta or {})),
                )
                if scenes is not None:
                    self._save_in(cur, scenes, progress)

    # transactions ---------------------------------------------------------------------------------------------
    @contextmanager
    def _write(self) -> Iterator[Any]:
        """One write transaction; commits on success, rolls back on any error (also KeyboardInterrupt). Waiting
        longer than :data:`LOCK_TIMEOUT_S` for another writer raises :class:`MemoryBusyError`."""
        conn = self._live()
        try:
            self._engine.begin_write(conn)
        except Exception as e:
            if _is_lock_error(e):
                raise self._busy() from None
            raise
        cur = conn.cursor()
        try:
            yield cur
        except BaseException as e:
            self._abort(e)
            if isinstance(e, Exception) and _is_lock_error(e):
                raise self._busy() from None
            raise
        conn.execute("COMMIT")

    def _abort(self, error: BaseException) -> None:
        """Roll back the open transaction after ``error``. Interrupted (Ctrl-C) on PostgreSQL, the connection may be
        in the middle of a statement or a pipeline whose answers never come: it is closed instead (the server
        rolls the transaction back) and the next transaction opens a new one, so an interrupted writer never hangs."""
        conn = self._conn
        if self._engine.name == "postgresql" and not isinstance(error, Exception):
            with suppress(Exception):
                conn.close()
            return
        try:
            conn.execute("ROLLBACK")
        except Exception:
            if self._engine.name != "postgresql":
                raise
            with suppress(Exception):
                conn.close()

    def _live(self) -> Any:
        """The connection, reopened if a PostgreSQL connection was closed by :meth:`_abort`."""
        conn = self._conn
        if conn is not None and getattr(conn, "closed", False):
            conn = self._conn = self._engine.connect()
        return conn

    def _busy(self) -> MemoryBusyError:
        return MemoryBusyError(
            f"{self.location}: another process held the memory's write lock for more than {LOCK_TIMEOUT_S:g} s, so "
            "this change was not made (nothing was written). Fix: retry when the other writer has finished; writers "
            "take turns, and a long import holds the lock until it commits"
        )

    @contextmanager
    def _read(self) -> Iterator[Any]:
        """One read transaction (one consistent snapshot)."""
        conn = self._live()
        self._engine.begin_read(conn)
        cur = conn.cursor()
        try:
            yield cur
        except BaseException as e:
            self._abort(e)
            raise
        conn.execute("ROLLBACK")

    def _q(self, cur: Any, sql: str, params: Sequence[Any] = ()) -> Any:
        return cur.execute(self._engine.sql(sql), tuple(params))

    def _bump(self, cur: Any) -> int:
        """Lock the memory row (serialises writers) and return the memory's next version."""
        row = self._q(cur, "SELECT version FROM memory WHERE id = 1" + (" FOR UPDATE" if self._engine.name == "postgresql" else "")).fetchone()
        if row is None:
            raise _fail(self.location, "memory", "the memory row is missing", "restore the memory from an export")
        version = int(row[0]) + 1
        self._q(cur, "UPDATE memory SET version = ? WHERE id = 1", (version,))
        return version

    def close(self) -> None:
        """Close the connection (idempotent)."""
        conn, self._conn = getattr(self, "_conn", None), None
        if conn is not None:
            conn.close()

    def __enter__(self) -> DbStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        with suppress(Exception):
            self.close()

    @property
    def engine(self) -> str:
        """``"sqlite"`` or ``"postgresql"``."""
        return self._engine.name

    # reading --------------------------------------------------------------------------------------------------
    @property
    def meta(self) -> dict[str, Any]:
        """The memory's free metadata (a copy; change it with :meth:`set_meta`)."""
        with self._read() as cur:
            return json.loads(self._q(cur, "SELECT meta FROM memory WHERE id = 1").fetchone()[0])

    def version(self) -> int:
        """The memory's version counter: +1 with every committed change (save, remove, meta, cache update)."""
        with self._read() as cur:
            return int(self._q(cur, "SELECT version FROM memory WHERE id = 1").fetchone()[0])

    def scene_version(self, scene_id: str) -> int:
        """The memory version at the scene's last change (grows monotonically, also across remove + re-save)."""
        with self._read() as cur:
            row = self._q(cur, "SELECT version FROM scenes WHERE scene_id = ?", (scene_id,)).fetchone()
        if row is None:
            self._missing(scene_id)
        return int(row[0])

    def scene_ids(self) -> list[str]:
        """Scene ids in the order scenes were first saved."""
        with self._read() as cur:
            return [r[0] for r in self._q(cur, "SELECT scene_id FROM scenes ORDER BY position").fetchall()]

    def scene_counts(self) -> list[tuple[str, int]]:
        """(scene id, object count) for every scene, in order (one query)."""
        with self._read() as cur:
            rows = self._q(cur, "SELECT scene_id, n_objects FROM scenes ORDER BY position").fetchall()
        return [(r[0], int(r[1])) for r in rows]

    def n_objects(self, scene_id: str) -> int:
        """Object count of a scene (no scene read)."""
        with self._read() as cur:
            row = self._q(cur, "SELECT n_objects FROM scenes WHERE scene_id = ?", (scene_id,)).fetchone()
        if row is None:
            self._missing(scene_id)
        return int(row[0])

    def __len__(self) -> int:
        with self._read() as cur:
            return int(self._q(cur, "SELECT COUNT(*) FROM scenes").fetchone()[0])

    def __contains__(self, scene_id: object) -> bool:
        if not isinstance(scene_id, str):
            return False
        with self._read() as cur:
            return self._q(cur, "SELECT 1 FROM scenes WHERE scene_id = ?", (scene_id,)).fetchone() is not None

    def _missing(self, scene_id: str) -> Any:
        import difflib

        ids = self.scene_ids()
        close = difflib.get_close_matches(str(scene_id), ids, n=3)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise KeyError(
            f"Memory {self.location!r} has no scene {scene_id!r}.{hint} It has {len(ids)} scene(s); "
            + fix("see DbStore.scene_ids().", f"list them with `frame memory info {self.location}`.")
        )

    def load(self, scene_id: str) -> Scene:
        """Load one scene from one consistent snapshot (never half of a concurrent save).

        Raises:
            KeyError: no such scene (close ids are suggested).
            MemoryFormatError: the stored rows break the format (named, with the fix).
        """
        with self._read() as cur:
            scene = self._load(cur, scene_id)
        if scene is None:
            self._missing(scene_id)
        assert scene is not None
        return scene

    def load_with_version(self, scene_id: str) -> tuple[Scene, int]:
        """The scene and its version, read in the same snapshot (for a reader that caches scenes)."""
        with self._read() as cur:
            scene = self._load(cur, scene_id)
            row = self._q(cur, "SELECT version FROM scenes WHERE scene_id = ?", (scene_id,)).fetchone()
        if scene is None or row is None:
            self._missing(scene_id)
        assert scene is not None
        return scene, int(row[0])

    def _load(self, cur: Any, scene_id: str) -> Scene | None:
        eng = self._engine
        src = f"{self.location} scene {scene_id!r}"
        row = self._q(cur, "SELECT n_objects, meta FROM scenes WHERE scene_id = ?", (scene_id,)).fetchone()
        if row is None:
            return None
        n = int(row[0])
        meta = json.loads(row[1])
        objects = []
        for r in self._q(
            cur,
            "SELECT object_id, asset_id, category, labels, cx, cy, cz, sx, sy, sz, room, caption, short_caption, extra "
            "FROM objects WHERE scene_id = ? ORDER BY row_index",
            (scene_id,),
        ).fetchall():
            objects.append({
                "object_id": r[0], "asset_id": r[1], "category": r[2], "labels": json.loads(r[3]),
                "center": [float(r[4]), float(r[5]), float(r[6])], "size": [float(r[7]), float(r[8]), float(r[9])],
                "room": r[10], "caption": r[11], "short_caption": r[12], "extra": json.loads(r[13]),
            })
        rooms = [
            {"room_id": r[0], "room_type": r[1]}
            for r in self._q(cur, "SELECT room_id, room_type FROM rooms WHERE scene_id = ? ORDER BY position", (scene_id,))
        ]
        edges = [
            {"subject": r[0], "relation": r[1], "object": r[2]}
            for r in self._q(
                cur, "SELECT subject, relation, object FROM edges WHERE scene_id = ? ORDER BY position", (scene_id,)
            )
        ]
        arrays: dict[str, np.ndarray] = {}
        specs = self._q(
            cur, "SELECT name, dtype, n_rows, n_cols, layout, data FROM arrays WHERE scene_id = ? ORDER BY name",
            (scene_id,),
        ).fetchall()
        for name, dtype, n_rows, n_cols, layout, data in specs:
            where = f"arrays[{name!r}]"
            if dtype != "float32" or int(n_rows) != n:
                raise _fail(src, where, f"is {dtype} [{n_rows}, {n_cols}] for a scene of {n} objects",
                            "re-save the scene (every array is float32 [n_objects, d])")
            n_cols = int(n_cols)
            if layout == "blob":
                buf = eng.to_bytes(data)
            else:
                by_id = self._score_rows(cur, scene_id, name)
                have = [by_id[o["object_id"]] for o in objects if o["object_id"] in by_id]
                if len(have) != n:
                    raise _fail(src, where, f"has score rows for {len(have)} of the scene's {n} objects",
                                "recompute the cache (DbStore.update_cache) or re-save the scene")
                buf = b"".join(eng.to_bytes(p) for p in have)
            if len(buf) != 4 * n * n_cols:
                raise _fail(src, where, f"holds {len(buf)} bytes, not {4 * n * n_cols} (float32 [{n}, {n_cols}])",
                            "re-save the scene")
            arrays[name] = np.frombuffer(buf, dtype="<f4").reshape(n, n_cols).copy()
        doc = {
            "format": SCENE_FORMAT, "version": SCENE_VERSION, "scene_id": scene_id, "meta": meta, "rooms": rooms,
            "objects": objects, "edges": edges,
            "arrays": {k: {"shape": list(a.shape), "dtype": "float32"} for k, a in arrays.items()},
            "arrays_sha256": "",
        }
        _validate_scene_doc(doc, src)
        if len(objects) != n:
            raise _fail(src, "n_objects", f"is {n} but {len(objects)} object rows are stored", "re-save the scene")
        return Scene(
            scene_id=scene_id,
            objects=[
                ObjectNode(
                    object_id=o["object_id"], asset_id=o["asset_id"], category=o["category"], labels=dict(o["labels"]),
                    center=tuple(o["center"]), size=tuple(o["size"]), room=o["room"], caption=o["caption"],
                    short_caption=o["short_caption"], extra=o["extra"],
                )
                for o in objects
            ],
            arrays=arrays,
            edges=[Edge(e["subject"], e["relation"], e["object"]) for e in edges],
            rooms=[Room(r["room_id"], r["room_type"]) for r in rooms],
            meta=meta,
        )

    def iter_scenes(self, progress: bool = False) -> Iterator[Scene]:
        """Yield every scene in order; progress on stderr when ``progress``."""
        from frame_retrieval._progress import progress_iter

        for sid in progress_iter(self.scene_ids(), "reading scenes", "scene", enabled=progress):
            yield self.load(sid)

    def __iter__(self) -> Iterator[Scene]:
        return self.iter_scenes()

    def content_hash(self, *, include_caches: bool = False) -> str:
        """Stable sha256 (hex) of the memory content, equal to :meth:`MemoryStore.content_hash` for the same content
        (``include_caches=False``, the default). With ``include_caches=True`` every ``cache.*`` array and
        ``meta["caches"]`` count too (a content hash, so it is equal for equal content on SQLite and PostgreSQL; the
        folder store's variant hashes file bytes instead)."""
        col = "full_sha256" if include_caches else "content_sha256"
        with self._read() as cur:
            meta = json.loads(self._q(cur, "SELECT meta FROM memory WHERE id = 1").fetchone()[0])
            per = dict(self._q(cur, f"SELECT scene_id, {col} FROM scenes").fetchall())
        return memory_content_hash(meta, per)

    def _score_rows(self, cur: Any, sid: str, name: str) -> dict[str, Any]:
        """object id -> stored score vector of cache ``name`` in scene ``sid``. Joined to the objects in Python, not
        in SQL: PostgreSQL's plan for the join right after a bulk import (no statistics yet) is a nested loop,
        quadratic in the objects of a scene (0.13 s for 1,000 objects)."""
        return dict(self._q(cur, "SELECT object_id, scores FROM score_rows WHERE scene_id = ? AND name = ?",
                            (sid, name)).fetchall())

    def read_scores(
        self, name: str, scene_ids: Sequence[str] | None = None
    ) -> list[tuple[str, list[str], Any, np.ndarray | None]]:
        """The score cache ``name`` (``cache.<probe hash>``) of every scene (or of ``scene_ids``, in that order),
        read in **one snapshot** without loading the scenes' objects or embeddings (what a cross-scene search
        reads): per scene ``(scene_id, object ids in row order, meta["caches"][name] or None, scores)``, the scores
        float32 ``[n_objects, n_cols]``, or None when the scene has no such cache or it lacks a row for an object
        (check validity with :func:`frame_retrieval.probes.cache.stored_cache_status`).

        Raises:
            KeyError: a scene of ``scene_ids`` is not in the memory (close ids are suggested).
        """
        out: list[tuple[str, list[str], Any, np.ndarray | None]] = []
        missing = None
        with self._read() as cur:
            if scene_ids is None:
                scenes = self._q(cur, "SELECT scene_id, meta FROM scenes ORDER BY position").fetchall()
            else:
                scenes = []
                for sid in scene_ids:
                    row = self._q(cur, "SELECT scene_id, meta FROM scenes WHERE scene_id = ?", (sid,)).fetchone()
                    if row is None:
                        missing = sid
                        break
                    scenes.append(row)
                if missing is not None:
                    scenes = []
            for sid, meta_text in scenes:
                caches = json.loads(meta_text).get(CACHE_META_KEY)
                info = caches.get(name) if isinstance(caches, dict) else None
                spec = self._q(cur, "SELECT n_cols, layout FROM arrays WHERE scene_id = ? AND name = ?",
                               (sid, name)).fetchone()
                ids = [r[0] for r in self._q(
                    cur, "SELECT object_id FROM objects WHERE scene_id = ? ORDER BY row_index", (sid,)).fetchall()]
                scores = None
                if spec is not None and spec[1] == "rows":
                    by_id = self._score_rows(cur, sid, name)
                    n_cols = int(spec[0])
                    if all(oid in by_id for oid in ids):
                        buf = b"".join(self._engine.to_bytes(by_id[oid]) for oid in ids)
                        if len(buf) == 4 * n_cols * len(ids):
                            scores = np.frombuffer(buf, dtype="<f4").reshape(len(ids), n_cols)
                out.append((str(sid), ids, info, scores))
        if missing is not None:
            self._missing(missing)
        return out

    # writing --------------------------------------------------------------------------------------------------
    def save(self, scene: Scene) -> None:
        """Add or replace a scene, in one transaction.

        Raises:
            MemoryFormatError: the scene breaks the format; nothing is written and the stored version is untouched.
        """
        self.save_many([scene])

    def save_many(
        self,
        scenes: Iterable[Scene],
        progress: bool = False,
        *,
        replace_all: bool = False,
        meta: Mapping[str, Any] | None = None,
    ) -> int:
        """Add or replace several scenes in **one** transaction: all of them are stored, or (on any error, a
        validation error included, or a kill) none. With ``replace_all`` every other scene is removed in the same
        transaction (a ``--force`` import that never leaves the memory empty); ``meta`` replaces the memory's meta
        in it too. Returns the number of scenes saved."""
        meta_doc = None if meta is None else _jsonable(dict(meta), self.location, "meta")
        with self._write() as cur:
            written = self._save_in(cur, scenes, progress)
            if replace_all:
                for (old,) in self._q(cur, "SELECT scene_id FROM scenes").fetchall():
                    if old not in written:
                        self._delete_scene(cur, old)
            if meta_doc is not None:
                self._q(cur, "UPDATE memory SET meta = ? WHERE id = 1", (_canon(meta_doc),))
        return len(written)

    def _save_in(self, cur: Any, scenes: Iterable[Scene], progress: bool) -> set[str]:
        """Validate and write ``scenes`` inside the open write transaction; returns their ids."""
        from frame_retrieval._progress import progress_iter

        items: Iterable[Scene] = progress_iter(scenes, "saving scenes", "scene", enabled=progress)
        version = self._bump(cur)
        written: set[str] = set()
        for scene in items:
            sid = str(scene.scene_id) if isinstance(scene, Scene) else "?"
            doc, _, _, arrays = _prepare(scene, f"scene {sid!r} (saving to {self.location})")
            self._write_scene(cur, doc, arrays, version)
            written.add(sid)
        return written

    def _write_scene(self, cur: Any, doc: dict[str, Any], arrays: Mapping[str, np.ndarray], version: int) -> None:
        sid = doc["scene_id"]
        row = self._q(cur, "SELECT position FROM scenes WHERE scene_id = ?", (sid,)).fetchone()
        if row is None:
            position = int(self._q(cur, "SELECT COALESCE(MAX(position), -1) + 1 FROM scenes").fetchone()[0])
        else:
            position = int(row[0])
            self._delete_scene(cur, sid)
        content = _content_hash(doc, arrays, include_caches=False)
        full = _content_hash(doc, arrays, include_caches=True)
        self._q(
            cur,
            "INSERT INTO scenes (scene_id, position, n_objects, meta, version, content_sha256, full_sha256) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            (sid, position, len(doc["objects"]), _canon(doc["meta"]), version, content, full),
        )
        self._insert_objects(cur, sid, doc["objects"], 0)
        self._insert_rows(cur, "INSERT INTO rooms (scene_id, position, room_id, room_type) VALUES (?, ?, ?, ?)",
                          [(sid, i, r["room_id"], r["room_type"]) for i, r in enumerate(doc["rooms"])])
        self._insert_rows(
            cur, "INSERT INTO edges (scene_id, position, subject, relation, object) VALUES (?, ?, ?, ?, ?)",
            [(sid, i, e["subject"], e["relation"], e["object"]) for i, e in enumerate(doc["edges"])],
        )
        ids = [o["object_id"] for o in doc["objects"]]
        for name, arr in arrays.items():
            self._insert_array(cur, sid, name, arr, ids)

    def _insert_rows(self, cur: Any, sql: str, rows: list[tuple[Any, ...]]) -> None:
        if rows:
            cur.executemany(self._engine.sql(sql), rows)

    def _insert_objects(self, cur: Any, sid: str, objects: list[dict[str, Any]], start: int) -> None:
        self._insert_rows(
            cur,
            "INSERT INTO objects (scene_id, row_index, object_id, asset_id, category, labels, cx, cy, cz, sx, sy, sz, "
            "room, caption, short_caption, extra) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (sid, start + i, o["object_id"], o["asset_id"], o["category"], _canon(o["labels"]), *map(float, o["center"]),
                 *map(float, o["size"]), o["room"], o["caption"], o["short_caption"], _canon(o["extra"]))
                for i, o in enumerate(objects)
            ],
        )

    def _insert_array(self, cur: Any, sid: str, name: str, arr: np.ndarray, ids: list[str]) -> None:
        a = np.ascontiguousarray(arr, dtype="<f4")
        if name.startswith(CACHE_PREFIX):
            self._q(cur, "INSERT INTO arrays (scene_id, name, dtype, n_rows, n_cols, layout, data) "
                         "VALUES (?, ?, 'float32', ?, ?, 'rows', NULL)", (sid, name, a.shape[0], a.shape[1]))
            self._insert_score_rows(cur, sid, name, ids, a)
        else:
            self._q(cur, "INSERT INTO arrays (scene_id, name, dtype, n_rows, n_cols, layout, data) "
                         "VALUES (?, ?, 'float32', ?, ?, 'blob', ?)", (sid, name, a.shape[0], a.shape[1], a.tobytes()))

    def _insert_score_rows(self, cur: Any, sid: str, name: str, ids: Sequence[str], block: np.ndarray) -> None:
        """Insert one score row per object (``block`` ``[len(ids), n_cols]``): the float32 vector, and on
        PostgreSQL the same values as ``real[]`` (schema 2) for ranking in SQL."""
        a = np.ascontiguousarray(block, dtype="<f4")
        if getattr(self, "_pg_vectors", False):
            self._insert_rows(
                cur, "INSERT INTO score_rows (scene_id, name, object_id, scores, vec) VALUES (?, ?, ?, ?, ?::real[])",
                [(sid, name, oid, a[i].tobytes(), a[i].tolist()) for i, oid in enumerate(ids)],
            )
        else:
            self._insert_rows(cur, "INSERT INTO score_rows (scene_id, name, object_id, scores) VALUES (?, ?, ?, ?)",
                              [(sid, name, oid, a[i].tobytes()) for i, oid in enumerate(ids)])

    def _delete_scene(self, cur: Any, sid: str) -> None:
        for table in ("score_rows", "arrays", "edges", "rooms", "objects", "scenes"):
            self._q(cur, f"DELETE FROM {table} WHERE scene_id = ?", (sid,))

    def remove(self, scene_id: str) -> None:
        """Remove a scene and everything it holds, in one transaction."""
        with self._write() as cur:
            if self._q(cur, "SELECT 1 FROM scenes WHERE scene_id = ?", (scene_id,)).fetchone() is None:
                missing = True
            else:
                missing = False
                self._bump(cur)
                self._delete_scene(cur, scene_id)
        if missing:
            self._missing(scene_id)

    def set_meta(self, meta: Mapping[str, Any]) -> None:
        """Replace the memory's free metadata (one transaction)."""
        doc = _jsonable(dict(meta), self.location, "meta")
        with self._write() as cur:
            self._bump(cur)
            self._q(cur, "UPDATE memory SET meta = ? WHERE id = 1", (_canon(doc),))

    # incremental updates --------------------------------------------------------------------------------------
    def _restamp(self, cur: Any, scene: Scene, version: int) -> None:
        """Recompute the scene's digests and counters after an incremental change (inside the transaction)."""
        doc, _, _, arrays = _prepare(scene, f"scene {scene.scene_id!r} (saving to {self.location})")
        self._q(
            cur,
            "UPDATE scenes SET n_objects = ?, meta = ?, version = ?, content_sha256 = ?, full_sha256 = ? "
            "WHERE scene_id = ?",
            (scene.n_objects, _canon(doc["meta"]), version, _content_hash(doc, arrays, include_caches=False),
             _content_hash(doc, arrays, include_caches=True), scene.scene_id),
        )

    def _load_for_update(self, cur: Any, scene_id: str) -> Scene:
        scene = self._load(cur, scene_id)
        if scene is None:
            raise KeyError(f"Memory {self.location!r} has no scene {scene_id!r}; nothing was changed.")
        return scene

    def update_cache(
        self,
        scene_id: str,
        name: str,
        info: Mapping[str, Any],
        scores: np.ndarray,
        object_ids: Sequence[str] | None = None,
    ) -> None:
        """Store or update one probe score cache of a scene, in one transaction, touching only the given rows.

        Args:
            scene_id: the scene.
            name: the cache array name, ``"cache.<probe hash>"``.
            info: the cache description stored at ``scene.meta["caches"][name]`` (attributes, input, hash, ...).
            scores: ``[len(object_ids), n_cols]`` float32 scores (rows in ``object_ids`` order).
            object_ids: the objects whose rows to write (default: every object of the scene, in order). Rows of
                other objects are kept; a new cache must cover every object.

        Raises:
            KeyError: no such scene or object. ValueError / MemoryFormatError: a wrong name or shape, non-finite
            scores, or a new cache that does not cover every object. Nothing is changed then.
        """
        self.update_caches([(scene_id, name, info, scores, object_ids)])

    def update_caches(
        self,
        items: Iterable[tuple[str, str, Mapping[str, Any], np.ndarray, Sequence[str] | None]],
    ) -> int:
        """:meth:`update_cache` for several ``(scene_id, name, info, scores, object_ids)`` in **one** transaction
        (``frame probes cache``: every scene's cache is stored, or on any error none). Returns how many."""
        n = 0
        with self._write() as cur:
            version = self._bump(cur)
            for scene_id, name, info, scores, object_ids in items:
                self._update_cache_in(cur, version, scene_id, name, info, scores, object_ids)
                n += 1
        return n

    def _update_cache_in(
        self,
        cur: Any,
        version: int,
        scene_id: str,
        name: str,
        info: Mapping[str, Any],
        scores: np.ndarray,
        object_ids: Sequence[str] | None,
    ) -> None:
        if not isinstance(name, str) or not name.startswith(CACHE_PREFIX):
            raise ValueError(f"A score cache name starts with {CACHE_PREFIX!r} (got {name!r}); use 'cache.<probe hash>'.")
        block = np.ascontiguousarray(np.asarray(scores), dtype="<f4")
        scene = self._load_for_update(cur, scene_id)
        ids = list(object_ids) if object_ids is not None else scene.object_ids
        if block.ndim != 2 or block.shape[0] != len(ids):
            raise ValueError(f"Scores for cache {name!r} have shape {block.shape}; expected [{len(ids)}, n_cols].")
        rows = [scene.index_of(oid) for oid in ids]
        old = scene.arrays.get(name)
        if old is None:
            if len(set(rows)) != scene.n_objects:
                raise ValueError(
                    f"Cache {name!r} is new in scene {scene_id!r}: give scores for all {scene.n_objects} objects "
                    f"(got {len(set(rows))})."
                )
            full = np.zeros((scene.n_objects, block.shape[1]), dtype=np.float32)
        elif old.shape[1] != block.shape[1]:
            raise ValueError(
                f"Cache {name!r} has {old.shape[1]} columns; the scores have {block.shape[1]}. A cache with other "
                "columns is a new cache: remove this one first (DbStore.remove_cache) or give all objects' rows."
            )
        else:
            full = old.copy()
        full[rows] = block
        scene.arrays[name] = full
        caches = dict(scene.meta.get(CACHE_META_KEY) or {})
        caches[name] = dict(info)
        scene.meta = {**scene.meta, CACHE_META_KEY: caches}
        self._restamp(cur, scene, version)  # validates (finite, JSON-able info) before any row is written
        if old is None:
            self._insert_array(cur, scene_id, name, full, scene.object_ids)
        else:
            self._insert_rows(cur, "DELETE FROM score_rows WHERE scene_id = ? AND name = ? AND object_id = ?",
                              [(scene_id, name, oid) for oid in ids])
            self._insert_score_rows(cur, scene_id, name, ids, block)

    def remove_cache(self, scene_id: str, name: str) -> None:
        """Drop one score cache (its rows and its ``meta["caches"]`` entry), in one transaction."""
        with self._write() as cur:
            version = self._bump(cur)
            scene = self._load_for_update(cur, scene_id)
            if name not in scene.arrays:
                raise KeyError(f"Scene {scene_id!r} has no cache {name!r} (it has: {sorted(scene.arrays)}).")
            del scene.arrays[name]
            caches = {k: v for k, v in (scene.meta.get(CACHE_META_KEY) or {}).items() if k != name}
            scene.meta = {k: v for k, v in scene.meta.items() if k != CACHE_META_KEY}
            if caches:
                scene.meta[CACHE_META_KEY] = caches
            self._restamp(cur, scene, version)
            self._q(cur, "DELETE FROM arrays WHERE scene_id = ? AND name = ?", (scene_id, name))
            self._q(cur, "DELETE FROM score_rows WHERE scene_id = ? AND name = ?", (scene_id, name))

    def add_objects(self, scene_id: str, nodes: Sequence[ObjectNode], rows: Mapping[str, np.ndarray]) -> range:
        """Append objects to a stored scene (rules of :meth:`Scene.add_objects`: rows for every array, score caches
        included), in one transaction: the new objects' rows and score rows are inserted, the embedding blobs
        rewritten. Returns the new row indices."""
        with self._write() as cur:
            version = self._bump(cur)
            scene = self._load_for_update(cur, scene_id)
            new = scene.add_objects(nodes, rows)
            self._restamp(cur, scene, version)
            doc, _, _, arrays = _prepare(scene, f"scene {scene_id!r} (saving to {self.location})")
            self._insert_objects(cur, scene_id, doc["objects"][new.start:], new.start)
            added = scene.object_ids[new.start:]
            for name, arr in arrays.items():
                if name.startswith(CACHE_PREFIX):
                    self._insert_score_rows(cur, scene_id, name, added, arr[new.start:])
                    self._q(cur, "UPDATE arrays SET n_rows = ? WHERE scene_id = ? AND name = ?",
                            (scene.n_objects, scene_id, name))
                else:
                    self._q(cur, "UPDATE arrays SET n_rows = ?, data = ? WHERE scene_id = ? AND name = ?",
                            (scene.n_objects, np.ascontiguousarray(arr, dtype="<f4").tobytes(), scene_id, name))
        return new

    def remove_objects(self, scene_id: str, ids: Iterable[str]) -> np.ndarray:
        """Remove objects from a stored scene (their rows, score rows and edges), in one transaction; returns the
        old row indices kept (as :meth:`Scene.remove_objects`)."""
        drop = list(dict.fromkeys(ids))
        with self._write() as cur:
            version = self._bump(cur)
            scene = self._load_for_update(cur, scene_id)
            kept = scene.remove_objects(drop)
            self._restamp(cur, scene, version)
            self._insert_rows(cur, "DELETE FROM score_rows WHERE scene_id = ? AND object_id = ?",
                              [(scene_id, oid) for oid in drop])
            self._insert_rows(cur, "DELETE FROM objects WHERE scene_id = ? AND object_id = ?",
                              [(scene_id, oid) for oid in drop])
            # renumber the remaining objects (two steps: row_index is part of the primary key)
            self._q(cur, "UPDATE objects SET row_index = -1 - row_index WHERE scene_id = ?", (scene_id,))
            self._insert_rows(cur, "UPDATE objects SET row_index = ? WHERE scene_id = ? AND object_id = ?",
                              [(i, scene_id, oid) for i, oid in enumerate(scene.object_ids)])
            self._q(cur, "DELETE FROM edges WHERE scene_id = ?", (scene_id,))
            self._insert_rows(
                cur, "INSERT INTO edges (scene_id, position, subject, relation, object) VALUES (?, ?, ?, ?, ?)",
                [(scene_id, i, e.subject, e.relation, e.object) for i, e in enumerate(scene.edges)],
            )
            for name, arr in scene.arrays.items():
                if name.startswith(CACHE_PREFIX):
                    self._q(cur, "UPDATE arrays SET n_rows = ? WHERE scene_id = ? AND name = ?",
                            (scene.n_objects, scene_id, name))
                else:
                    self._q(cur, "UPDATE arrays SET n_rows = ?, data = ? WHERE scene_id = ? AND name = ?",
                            (scene.n_objects, np.ascontiguousarray(arr, dtype="<f4").tobytes(), scene_id, name))
        return kept

    # ranking in SQL (PostgreSQL) ------------------------------------------------------------------------------
    def cache_states(
        self, name: str, scene_ids: Sequence[str] | None = None
    ) -> list[tuple[str, int, Any, int | None, bool]]:
        """Per scene (all, in memory order, or ``scene_ids`` in that order), what a search needs to trust the stored
        score cache ``name`` without reading it: ``(scene_id, n_objects, meta["caches"][name] or None, n_cols or
        None, rows_match)``, ``rows_match`` true when the cache's recorded ``object_ids`` are the scene's objects in
        row order and every object has a score row. One snapshot; the object ids are compared inside the server.
        PostgreSQL only (what :func:`frame_retrieval.search.search_in_sql` needs).

        Raises:
            KeyError: a scene of ``scene_ids`` is not in the memory (close ids are suggested).
            MemoryFormatError: the engine is not PostgreSQL.
        """
        if self._engine.name != "postgresql":
            raise _fail(self.location, "", "checks caches in SQL only on PostgreSQL",
                        "read the caches with read_scores (frame_retrieval.search does)")
        with self._read() as cur:
            rows = self._q(cur, (
                "SELECT s.scene_id, s.n_objects, s.meta, a.n_cols, "
                "COALESCE(CAST(s.meta AS jsonb) -> 'caches' -> ? -> 'object_ids' = (SELECT COALESCE(jsonb_agg("
                "o.object_id ORDER BY o.row_index), '[]'::jsonb) FROM objects o WHERE o.scene_id = s.scene_id), false), "
                "(SELECT COUNT(*) FROM score_rows r WHERE r.scene_id = s.scene_id AND r.name = ?) "
                "FROM scenes s LEFT JOIN arrays a ON a.scene_id = s.scene_id AND a.name = ? AND a.layout = 'rows' "
                "ORDER BY s.position"
            ), (name, name, name)).fetchall()
        by_id = {str(r[0]): r for r in rows}
        wanted = list(scene_ids) if scene_ids is not None else [str(r[0]) for r in rows]
        out: list[tuple[str, int, Any, int | None, bool]] = []
        for sid in wanted:
            if sid not in by_id:
                self._missing(sid)
            _, n_obj, meta_text, n_cols, ids_match, n_rows = by_id[sid]
            caches = json.loads(meta_text).get(CACHE_META_KEY)
            info = caches.get(name) if isinstance(caches, dict) else None
            ok = bool(ids_match) and int(n_rows) == int(n_obj)
            out.append((sid, int(n_obj), info, None if n_cols is None else int(n_cols), ok))
        return out

    def rank_sql(
        self,
        name: str,
        scene_ids: Sequence[str],
        columns: Sequence[int],
        weights: Sequence[float],
        one_minus: Sequence[bool],
        k: int,
    ) -> list[tuple[str, int, str, float, list[float]]]:
        """The ``k`` best objects of ``scene_ids`` by the FRAME score on the stored cache ``name``, ranked inside
        PostgreSQL: ``sum_j w_j * s_j`` (``w_j * (1 - s_j)`` where ``one_minus``) over ``columns`` (0-based), in
        that order, in float8, divided by ``sum_j w_j``: the same IEEE operations as
        :func:`frame_retrieval.retrieval.score_objects`, so the same scores to the bit. Ties by the scene's place in
        ``scene_ids``, then row. Returns ``(scene_id, row, object_id, score, [s_j for each column])`` best first.
        Only for scenes whose cache is valid (see :meth:`cache_states`).

        Raises:
            MemoryFormatError: the engine is not PostgreSQL.
        """
        if self._engine.name != "postgresql":
            raise _fail(self.location, "", "ranks in SQL only on PostgreSQL", "rank in-process (frame_retrieval.search)")
        if not scene_ids or not columns:
            return []
        terms = []
        params: list[Any] = []
        for j, w, one in zip(columns, weights, one_minus, strict=True):
            s = f"CAST(r.vec[{int(j) + 1}] AS float8)"
            terms.append(f"((CAST(1 AS float8) - {s}) * CAST(%s AS float8))" if one else f"({s} * CAST(%s AS float8))")
            params.append(float(w))
        expr = terms[0]
        for t in terms[1:]:
            expr = f"({expr} + {t})"
        den = float(np.asarray(weights, dtype=np.float64).sum())
        evid = ", ".join(f"CAST(r.vec[{int(j) + 1}] AS float8)" for j in columns)  # the float32 value, exactly
        sql = (
            f"SELECT r.scene_id, o.row_index, r.object_id, ({expr}) / CAST(%s AS float8) AS score, {evid} "
            "FROM score_rows r "
            "JOIN unnest(CAST(%s AS text[])) WITH ORDINALITY AS q(scene_id, pos) ON q.scene_id = r.scene_id "
            "JOIN objects o ON o.scene_id = r.scene_id AND o.object_id = r.object_id "
            "WHERE r.name = %s ORDER BY score DESC, q.pos, o.row_index LIMIT %s"
        )
        with self._read() as cur:
            rows = cur.execute(sql, (*params, den, list(scene_ids), name, int(k))).fetchall()
        return [(str(r[0]), int(r[1]), str(r[2]), float(r[3]), [float(v) for v in r[4:]]) for r in rows]

    # maintenance ----------------------------------------------------------------------------------------------
    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        with self._read() as cur:
            return int(cur.execute("SELECT COALESCE(MAX(version), 0) FROM schema_version").fetchone()[0])

    def check(self) -> list[str]:
        """Integrity check: the engine's own check (SQLite ``integrity_check``, foreign keys), the schema version,
        rows that belong to no scene, and every scene loaded and its digests recomputed. Returns the problems found
        (empty: intact)."""
        problems: list[str] = []
        eng = self._engine
        if isinstance(eng, _SQLite):
            res = [r[0] for r in self._conn.execute("PRAGMA integrity_check").fetchall()]
            if res != ["ok"]:
                problems += [f"SQLite integrity_check: {r}" for r in res[:20]]
            fk = self._conn.execute("PRAGMA foreign_key_check").fetchall()
            if fk:
                problems.append(f"{len(fk)} row(s) break a foreign key (first: table {fk[0][0]})")
        if self.schema_version() != SCHEMA_VERSION:
            problems.append(f"schema version {self.schema_version()} (this build: {SCHEMA_VERSION})")
        with self._read() as cur:
            for table in ("objects", "rooms", "edges", "arrays"):
                n = self._q(cur, f"SELECT COUNT(*) FROM {table} t WHERE NOT EXISTS "
                                 "(SELECT 1 FROM scenes s WHERE s.scene_id = t.scene_id)").fetchone()[0]
                if n:
                    problems.append(f"{n} row(s) in {table} belong to no scene")
            n = self._q(cur, "SELECT COUNT(*) FROM score_rows r WHERE NOT EXISTS (SELECT 1 FROM objects o WHERE "
                             "o.scene_id = r.scene_id AND o.object_id = r.object_id)").fetchone()[0]
            if n:
                problems.append(f"{n} score row(s) belong to no object")
            if getattr(self, "_pg_vectors", False):  # the real[] copy that SQL ranks must equal the float32 vector
                bad = 0
                for scores, vec in cur.execute("SELECT scores, vec FROM score_rows"):
                    if vec is None or not np.array_equal(np.frombuffer(bytes(scores), dtype="<f4"),
                                                         np.asarray(vec, dtype=np.float32)):
                        bad += 1
                if bad:
                    problems.append(f"{bad} score row(s) whose real[] copy (score_rows.vec) differs from the scores")
            stored = {r[0]: (int(r[1]), r[2], r[3]) for r in self._q(
                cur, "SELECT scene_id, n_objects, content_sha256, full_sha256 FROM scenes").fetchall()}
        for sid in self.scene_ids():
            try:
                scene = self.load(sid)
            except (ValueError, KeyError) as e:
                problems.append(f"scene {sid!r}: {e}")
                continue
            n, content, full = stored.get(sid, (-1, "", ""))
            doc, _, _, arrays = _prepare(scene, f"scene {sid!r}")
            if scene.n_objects != n:
                problems.append(f"scene {sid!r}: {scene.n_objects} objects stored, n_objects says {n}")
            if _content_hash(doc, arrays, include_caches=False) != content:
                problems.append(f"scene {sid!r}: content differs from its recorded content_sha256")
            if _content_hash(doc, arrays, include_caches=True) != full:
                problems.append(f"scene {sid!r}: content (with caches) differs from its recorded full_sha256")
        return problems

    def vacuum(self) -> None:
        """Give free pages back and refresh the planner's statistics (SQLite ``VACUUM`` + WAL checkpoint,
        PostgreSQL ``VACUUM ANALYZE`` of the memory's tables)."""
        if isinstance(self._engine, _SQLite):
            self._conn.execute("VACUUM")
            self._conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        else:
            for table in ("memory", "scenes", "objects", "rooms", "edges", "arrays", "score_rows", "schema_version"):
                self._conn.execute(f"VACUUM ANALYZE {table}")

    def info(self) -> dict[str, Any]:
        """One JSON-ready summary: engine, location, schema and memory versions, meta, counts, scenes."""
        counts = self.scene_counts()
        return {
            "engine": self.engine,
            "location": self.location,
            "schema_version": self.schema_version(),
            "version": self.version(),
            "meta": self.meta,
            "n_scenes": len(counts),
            "n_objects": sum(n for _, n in counts),
            "scenes": [{"scene_id": s, "n_objects": n} for s, n in counts],
        }

    def __repr__(self) -> str:
        return f"DbStore({self.location!r}, engine={self.engine!r})"

    # added for the HTTP service (issue 10) ----------------------------------------------------------------------
    def scene_versions(self) -> list[tuple[str, int]]:
        """(scene id, scene version) of every scene in memory order, in one query (a reader following the memory
        compares them with what it holds)."""
        with self._read() as cur:
            rows = self._q(cur, "SELECT scene_id, version FROM scenes ORDER BY position").fetchall()
        return [(str(r[0]), int(r[1])) for r in rows]

    def change_objects(
        self,
        scene_id: str,
        *,
        add: Sequence[ObjectNode] = (),
        update: Sequence[ObjectNode] = (),
        remove: Iterable[str] = (),
        rows: Mapping[str, np.ndarray] | None = None,
        caches: Mapping[str, Mapping[str, Any]] | None = None,
        drop_arrays: Iterable[str] = (),
    ) -> Scene:
        """Remove, replace and append objects of a stored scene in **one** transaction, touching only their rows.

        Order inside the transaction: ``drop_arrays`` are removed (e.g. score caches of other probes that would no
        longer cover every object), the objects ``remove`` are removed, the objects ``update`` replace the stored
        objects with the same ids (row kept), the objects ``add`` are appended.

        Args:
            rows: array name -> ``[len(update) + len(add), d]`` float32 rows, those of ``update`` first. When adding,
                every array of the scene needs rows (:meth:`Scene.add_objects`); an array not named keeps the updated
                objects' rows.
            caches: cache name -> the new ``meta["caches"][name]`` entry, written with the change; its
                ``object_ids`` is set here to the scene's objects after the change (read in this transaction, so
                a concurrent writer's objects are counted).
            drop_arrays: array names to remove first (their meta entry under ``caches`` too).

        Returns:
            the scene as stored after the change.

        Raises:
            KeyError: no such scene, or an object to remove or update is not in it. ValueError /
            MemoryFormatError: a duplicate id, a missing or mis-shaped row block, a non-finite value. Nothing is
            changed then.
        """
        rows = dict(rows or {})
        add, update = list(add), list(update)
        drop = list(dict.fromkeys(remove))
        with self._write() as cur:
            version = self._bump(cur)
            scene = self._load_for_update(cur, scene_id)
            self._drop_arrays(cur, scene, drop_arrays)
            before = set(scene.arrays)
            idx, rows, start = _change_in_ram(scene, drop, update, add, rows, caches)
            self._restamp(cur, scene, version)  # validates the whole scene before any object row is written
            doc, _, _, arrays = _prepare(scene, f"scene {scene_id!r} (saving to {self.location})")
            if drop:
                self._remove_object_rows(cur, scene, drop, start)
            self._update_object_rows(cur, scene_id, [doc["objects"][i] for i in idx])
            if add:
                self._insert_objects(cur, scene_id, doc["objects"][start:], start)
            self._write_changed_arrays(
                cur, scene, arrays, before, rows, [n.object_id for n in update], idx, start, bool(drop or add)
            )
        return scene

    def _remove_object_rows(self, cur: Any, scene: Scene, drop: list[str], start: int) -> None:
        """Delete the removed objects ``drop`` (with their score rows) of :meth:`change_objects`, renumber the rows
        of the objects kept (the first ``start`` objects of ``scene``) and rewrite the scene's edges."""
        scene_id, ids = scene.scene_id, scene.object_ids
        self._insert_rows(
            cur, "DELETE FROM score_rows WHERE scene_id = ? AND object_id = ?", [(scene_id, oid) for oid in drop]
        )
        self._insert_rows(
            cur, "DELETE FROM objects WHERE scene_id = ? AND object_id = ?", [(scene_id, oid) for oid in drop]
        )
        self._q(cur, "UPDATE objects SET row_index = -1 - row_index WHERE scene_id = ?", (scene_id,))
        self._insert_rows(
            cur,
            "UPDATE objects SET row_index = ? WHERE scene_id = ? AND object_id = ?",
            [(i, scene_id, oid) for i, oid in enumerate(ids[:start])],
        )
        self._q(cur, "DELETE FROM edges WHERE scene_id = ?", (scene_id,))
        self._insert_rows(
            cur,
            "INSERT INTO edges (scene_id, position, subject, relation, object) VALUES (?, ?, ?, ?, ?)",
            [(scene_id, i, e.subject, e.relation, e.object) for i, e in enumerate(scene.edges)],
        )

    def _update_object_rows(self, cur: Any, scene_id: str, objects: list[dict[str, Any]]) -> None:
        """Write the fields of the updated ``objects`` (object documents, by id) over their stored rows."""
        self._insert_rows(
            cur,
            "UPDATE objects SET asset_id = ?, category = ?, labels = ?, cx = ?, cy = ?, cz = ?, sx = ?, sy = ?, "
            "sz = ?, room = ?, caption = ?, short_caption = ?, extra = ? WHERE scene_id = ? AND object_id = ?",
            [
                (
                    o["asset_id"],
                    o["category"],
                    _canon(o["labels"]),
                    *map(float, o["center"]),
                    *map(float, o["size"]),
                    o["room"],
                    o["caption"],
                    o["short_caption"],
                    _canon(o["extra"]),
                    scene_id,
                    o["object_id"],
                )
                for o in objects
            ],
        )

    def _drop_arrays(self, cur: Any, scene: Scene, names: Iterable[str]) -> None:
        """Remove the arrays ``names`` of ``scene`` (in RAM and stored), with their cache entry in the meta."""
        scene_id = scene.scene_id
        for name in names:
            if name in scene.arrays:
                del scene.arrays[name]
                self._q(cur, "DELETE FROM arrays WHERE scene_id = ? AND name = ?", (scene_id, name))
                self._q(cur, "DELETE FROM score_rows WHERE scene_id = ? AND name = ?", (scene_id, name))
                info = dict(scene.meta.get(CACHE_META_KEY) or {})
                if name in info:
                    del info[name]
                    scene.meta = {k: v for k, v in scene.meta.items() if k != CACHE_META_KEY}
                    if info:
                        scene.meta[CACHE_META_KEY] = info

    def _write_changed_arrays(self, cur: Any, scene: Scene, arrays: Mapping[str, np.ndarray], before: set[str],
                              rows: Mapping[str, np.ndarray], upd_ids: list[str], idx: list[int], start: int,
                              reshaped: bool) -> None:
        """Write what :meth:`change_objects` changed in each array: a new array whole, a score cache row by row
        (updated and added objects), another array whole when objects were added or removed or its rows given."""
        scene_id, ids = scene.scene_id, scene.object_ids
        added = ids[start:]
        for name, arr in arrays.items():
            if name not in before:  # a new array (the scene had no objects, or a cache given in full)
                self._insert_array(cur, scene_id, name, arr, ids)
            elif name.startswith(CACHE_PREFIX):
                if name in rows and upd_ids:
                    self._insert_rows(cur, "DELETE FROM score_rows WHERE scene_id = ? AND name = ? AND "
                                           "object_id = ?", [(scene_id, name, oid) for oid in upd_ids])
                new_rows = [(oid, idx[k]) for k, oid in enumerate(upd_ids)] if name in rows else []
                new_rows += [(oid, start + k) for k, oid in enumerate(added)]
                if new_rows:
                    self._insert_score_rows(cur, scene_id, name, [oid for oid, _ in new_rows],
                                            arr[[r for _, r in new_rows]])
                self._q(cur, "UPDATE arrays SET n_rows = ? WHERE scene_id = ? AND name = ?",
                        (scene.n_objects, scene_id, name))
            elif reshaped or name in rows:
                self._q(cur, "UPDATE arrays SET n_rows = ?, data = ? WHERE scene_id = ? AND name = ?",
                        (scene.n_objects, np.ascontiguousarray(arr, dtype="<f4").tobytes(), scene_id, name))


def _change_in_ram(
    scene: Scene,
    drop: list[str],
    update: list[ObjectNode],
    add: list[ObjectNode],
    rows: Mapping[str, Any],
    caches: Mapping[str, Mapping[str, Any]] | None,
) -> tuple[list[int], dict[str, np.ndarray], int]:
    """Make the change of :meth:`DbStore.change_objects` to ``scene`` in RAM: remove the objects ``drop``, replace
    the objects ``update`` (their rows from ``rows``), append ``add``, record ``caches`` in the meta. Return the
    updated objects' row indexes, the row blocks as float32 and the row of the first added object.

    Raises:
        KeyError: an object to remove or update is not in the scene. ValueError / MemoryFormatError: a duplicate id,
        a missing or mis-shaped row block.
    """
    if drop:
        scene.remove_objects(drop)
    idx = [scene.index_of(n.object_id) for n in update]
    if len(set(idx)) != len(idx):
        raise ValueError(f"Scene {scene.scene_id!r}: an object to update appears twice; give each object once.")
    blocks = _update_rows(scene, rows, idx, len(add))
    for i, node in zip(idx, update, strict=True):
        scene.objects[i] = node
    start = scene.n_objects
    if add:
        scene.add_objects(add, {name: block[len(update) :] for name, block in blocks.items()})
    if caches:
        info = dict(scene.meta.get(CACHE_META_KEY) or {})
        info.update({k: {**dict(v), "object_ids": scene.object_ids} for k, v in caches.items()})
        scene.meta = {**scene.meta, CACHE_META_KEY: info}
    return idx, blocks, start


def _update_rows(scene: Scene, rows: Mapping[str, Any], idx: list[int], n_add: int) -> dict[str, np.ndarray]:
    """Check the row blocks of :meth:`DbStore.change_objects` (``[len(idx) + n_add, d]`` each, the updated objects'
    rows first) and write the updated objects' rows into ``scene``'s arrays; return the blocks as float32."""
    scene_id, n_upd = scene.scene_id, len(idx)
    out: dict[str, np.ndarray] = {}
    for name, block in rows.items():
        block = np.asarray(block, dtype=np.float32)
        if block.ndim != 2 or block.shape[0] != n_upd + n_add:
            raise ValueError(
                f"Scene {scene_id!r}: rows for array {name!r} have shape {list(block.shape)}; expected "
                f"[{n_upd + n_add}, d] (the updated objects' rows, then the added objects')."
            )
        out[name] = block
        if n_upd:
            if name not in scene.arrays:
                raise ValueError(f"Scene {scene_id!r} has no array {name!r} to update rows of.")
            arr = scene.arrays[name].copy()
            if arr.shape[1] != block.shape[1]:
                raise ValueError(f"Scene {scene_id!r}: array {name!r} has {arr.shape[1]} columns; the rows "
                                 f"have {block.shape[1]}.")
            arr[idx] = block[:n_upd]
            scene.arrays[name] = arr
    return out


class SceneReader:
    """An in-process reader that keeps loaded scenes in RAM and reloads a scene only when its version moved.

    ``get(scene_id)`` costs one small query (the scene's version) when the scene is cached and unchanged, and one
    snapshot load otherwise; a scene changed by another process (or another store object) is noticed on the next
    ``get``. The scenes returned are shared: treat them as read-only (copy before editing).
    """

    def __init__(self, store: DbStore) -> None:
        self.store = store
        self._cache: dict[str, tuple[int, Scene]] = {}
        self.loads = 0  # how many times a scene was (re)loaded, for callers that report it

    def get(self, scene_id: str) -> Scene:
        """The current version of ``scene_id`` (KeyError when it is not, or no longer, in the memory)."""
        try:
            version = self.store.scene_version(scene_id)
        except KeyError:
            self._cache.pop(scene_id, None)
            raise
        hit = self._cache.get(scene_id)
        if hit is not None and hit[0] == version:
            return hit[1]
        scene, version = self.store.load_with_version(scene_id)
        self._cache[scene_id] = (version, scene)
        self.loads += 1
        return scene

    def forget(self, scene_id: str | None = None) -> None:
        """Drop one cached scene, or all of them."""
        if scene_id is None:
            self._cache.clear()
        else:
            self._cache.pop(scene_id, None)


# ------------------------------------------------------------------------------------------------------- by location
def open_store(location: str | os.PathLike[str]) -> DbStore | MemoryStore:
    """Open the memory at ``location``: a ``postgresql://`` URL, an SQLite file, a folder holding ``memory.db``
    (SQLite) or ``memory.json`` (the JSON + safetensors folder store). A folder holding both opens the database."""
    if is_postgres_location(location):
        return DbStore.open(location)
    path = Path(location)
    if path.is_dir() and not (path / DB_NAME).exists() and (path / INDEX_NAME).exists():
        return MemoryStore(path)
    if path.is_dir() and not (path / DB_NAME).exists():
        raise _fail(
            str(path), "", f"holds no memory (neither {DB_NAME} nor {INDEX_NAME})",
            fix(
                "point at a memory: an SQLite file, a folder made by `frame world build` / `frame import`, or a "
                "postgresql:// URL",
                "point --memory at an existing memory root (a folder made by `frame world build --out DIR` or "
                "`frame import ... --out DIR`), an SQLite memory file or a postgresql:// URL",
            ),
        )
    return DbStore.open(path)


def memory_location(value: str | os.PathLike[str]) -> str | Path:
    """A memory location as the caller gave it: a ``postgresql://`` URL kept verbatim (a ``Path`` would fold its
    ``//``), anything else a :class:`~pathlib.Path`. CLI options take ``--memory`` as text and pass it through this."""
    text = os.fspath(value)
    return text if is_postgres_location(text) else Path(text)


def location_key(value: str | os.PathLike[str]) -> str:
    """The location to record as provenance (``protocol.json``) and to compare: a path made absolute, a
    ``postgresql://`` URL without its password (give passwords through ``PGPASSWORD`` or ``~/.pgpass``)."""
    loc = memory_location(value)
    if isinstance(loc, Path):
        return str(loc.resolve())
    parts = urlsplit(loc)
    if parts.password is None:
        return loc
    host = parts.hostname or ""
    netloc = (f"{parts.username}@" if parts.username else "") + host + (f":{parts.port}" if parts.port else "")
    return urlunsplit((parts.scheme, netloc, parts.path, parts.query, parts.fragment))


def open_reader(location: str | os.PathLike[str]) -> DbStore | MemoryStore:
    """:func:`open_store` for the commands that read a memory (protocol build, probes, bench, query, search, serve):
    one entry point, so an SQLite file, a ``postgresql://`` URL and a memory folder all work. A file that is not an
    SQLite database gets the folder store's error (``is a file, not a memory root``)."""
    loc = memory_location(location)
    if isinstance(loc, Path) and loc.is_file() and not _is_sqlite_file(loc):
        return MemoryStore(loc)  # raises the folder store's error for a file
    return open_store(loc)


def is_memory(location: str | os.PathLike[str]) -> bool:
    """True when ``location`` looks like a memory without opening it: a ``postgresql://`` URL, an SQLite file, or a
    folder holding ``memory.db`` or ``memory.json``."""
    loc = memory_location(location)
    if isinstance(loc, str):
        return True
    if loc.is_dir():
        return (loc / DB_NAME).is_file() or (loc / INDEX_NAME).is_file()
    return _is_sqlite_file(loc)


def create_store(location: str | os.PathLike[str], meta: Mapping[str, Any] | None = None) -> DbStore:
    """Create an empty database memory: PostgreSQL for a ``postgresql://`` URL, else an SQLite file (a path ending in
    ``.db``/``.sqlite``/``.sqlite3``, or ``<folder>/memory.db`` for a folder or a path without such a suffix)."""
    return DbStore.create(location, meta)


def describe_store(store: DbStore | MemoryStore) -> dict[str, Any]:
    """:meth:`DbStore.info` for either kind of store (a folder reports engine ``"folder"``)."""
    if isinstance(store, DbStore):
        return store.info()
    rows = [{"scene_id": sid, "n_objects": store.n_objects(sid)} for sid in store.scene_ids()]
    return {
        "engine": "folder",
        "location": str(store.root),
        "meta": store.meta,
        "n_scenes": len(rows),
        "n_objects": sum(r["n_objects"] for r in rows),
        "scenes": rows,
    }


def check_store(store: DbStore | MemoryStore) -> list[str]:
    """The problems of a memory (empty: intact): :meth:`DbStore.check`, or for a folder every scene loaded (which
    verifies each file against the digests recorded in the index)."""
    if isinstance(store, DbStore):
        return store.check()
    problems = []
    for sid in store.scene_ids():
        try:
            store.load(sid)
        except (ValueError, OSError) as e:
            problems.append(f"scene {sid!r}: {e}")
    return problems


def import_folder(
    folder: str | os.PathLike[str],
    dest: str | os.PathLike[str],
    *,
    append: bool = False,
    force: bool = False,
    progress: bool = False,
) -> DbStore:
    """Copy a JSON + safetensors memory folder into a database memory (also: the migration of an existing folder).

    The scenes are read from the folder (each validated against its recorded digests) and written in **one**
    transaction: the destination gets all of them or, on any error or a kill, none.

    Args:
        folder: a memory root (``memory.json`` + ``scenes/``).
        dest: a ``postgresql://`` URL or an SQLite path (see :func:`create_store`).
        append: add to (and replace same-id scenes of) an existing memory; its meta is kept.
        force: replace an existing memory's scenes and meta (in one transaction: killed, it keeps the old memory).
    Returns:
        The open destination store.
    """
    if not is_postgres_location(folder):
        root = Path(folder)
        if root.is_dir() and (root / DB_NAME).exists() and not (root / INDEX_NAME).exists():
            raise _fail(
                str(root), "", f"holds a database memory ({DB_NAME}), not a memory folder (memory.json + scenes/)",
                fix(
                    f"read {str(root / DB_NAME)!r} where it is (every reader takes it), or write the folder format "
                    "first with export_folder(open_store(...), out) and import that",
                    f"every command reads {root / DB_NAME} where it is; to copy it into another database, export "
                    f"it first (`frame memory export {root} FOLDER`) and import that folder",
                ),
            )
    src = MemoryStore(folder)
    meta = src.meta
    try:
        return DbStore.create(dest, meta, src.iter_scenes(progress=progress), progress=False)
    except MemoryExistsError:
        if not (append or force):
            raise
    store = DbStore.open(dest)
    try:
        store.save_many(src.iter_scenes(progress=progress), replace_all=force, meta=meta if force else None)
    except BaseException:
        store.close()
        raise
    return store


def _is_creating(path: Path) -> bool:
    """A temporary file of a memory being created (:meth:`DbStore._create_sqlite_file`), or its WAL/journal files."""
    name = path.name
    return name.startswith(f".{DB_NAME}.") and any(
        name.endswith(".creating" + tail) for tail in ("", "-wal", "-shm", "-journal"))


def check_write_target(
    out: str | os.PathLike[str], *, force: bool = False, append: bool = False, can_append: bool = True
) -> str:
    """Refuse early (before any encoding work) when :func:`write_scenes` would refuse ``out``; returns the location
    the memory will be written to (an SQLite file path or the URL).

    Raises:
        FileExistsError: ``out`` holds a memory and neither ``force`` nor ``append`` is given, or holds other files.
    """
    return str(_write_target(out, force=force, append=append, can_append=can_append)[0])


def _write_target(
    out: str | os.PathLike[str], *, force: bool, append: bool, can_append: bool = True
) -> tuple[str | Path, bool, Path | None]:
    """``(location, a memory exists there, a folder holding an old JSON memory or None)`` for a writer."""
    loc = memory_location(out)
    legacy: Path | None = None
    if isinstance(loc, Path):
        if loc.is_file() and not _is_sqlite_file(loc):
            raise FileExistsError(f"--out {loc} is a file and not an SQLite memory; give a folder or a new *.db path.")
        if loc.is_dir():
            db_file = loc / DB_NAME
            if not db_file.exists():
                if (loc / INDEX_NAME).exists():
                    legacy = loc
                elif any(not _is_creating(p) for p in loc.iterdir()):  # a memory being created: not "other files"
                    raise FileExistsError(
                        f"--out {loc} is not empty and holds no memory ({DB_NAME} or {INDEX_NAME}), so it is not a "
                        "memory root. Choose an empty or new folder."
                    )
            loc = db_file
        elif loc.suffix not in SQLITE_SUFFIXES:
            loc = loc / DB_NAME
        exists = loc.exists()
    else:
        exists = _postgres_has_memory(loc)
    if legacy is not None and not (force or append):
        raise FileExistsError(
            f"--out {legacy} holds a memory (the JSON + safetensors folder format). Pass --force to replace it, "
            + ("--append to add the scenes to it (either moves it to memory.db), " if can_append else
               "(which moves it to memory.db) ")
            + "or choose an empty folder."
        )
    if exists and not (force or append):
        raise FileExistsError(
            f"--out {os.fspath(out)} already holds a memory"
            + ("" if os.fspath(out) == str(loc) else f" ({loc})")
            + (". Pass --force to replace it, --append to add the scenes to it, or choose another destination."
               if can_append else ". Pass --force to replace it, or choose another destination.")
        )
    return loc, exists, legacy


def write_scenes(
    out: str | os.PathLike[str],
    meta: Mapping[str, Any],
    scenes: Iterable[Scene],
    *,
    force: bool = False,
    append: bool = False,
    check_append: Callable[[DbStore | MemoryStore, Sequence[Scene]], None] | None = None,
    progress: bool = False,
) -> str:
    """Write ``scenes`` to the database memory at ``out``: what ``frame world build`` and every importer call.

    ``out`` is a ``postgresql://`` URL, an SQLite file (``*.db``, ``*.sqlite``, ``*.sqlite3``) or a folder (the
    memory is then ``<folder>/memory.db``). Every outcome is one transaction:

    - a new memory: built in a temporary file and linked into place (SQLite) or created in one transaction
      (PostgreSQL); killed, there is no memory, not a half one;
    - ``force``: the existing memory's scenes and meta are replaced in one transaction (readers see the old memory
      or the new one, never none);
    - ``append``: the scenes are added (same ids replaced only with ``force``, as ``check_append`` decides) in one
      transaction; two processes appending to one memory at once both keep every scene.

    A folder holding an old JSON + safetensors memory (``memory.json``, no ``memory.db``) is moved to
    ``memory.db``: with ``append`` its scenes and the new ones are written in one creation, with ``force`` only the
    new ones; the old ``memory.json`` and ``scenes/`` are removed once the database is committed.

    Args:
        out: where the memory is (see above).
        meta: the memory's meta (used when it is created or, with ``force``, replaced).
        scenes: the scenes to write, in order (a generator is consumed once, streaming, when no append is needed).
        check_append: called with the existing store and the new scenes before an append (raise to refuse).
    Returns:
        The location written (the SQLite file's path or the URL).
    Raises:
        FileExistsError: a memory (or other files) exists at ``out`` and neither ``force`` nor ``append`` is given.
        MemoryFormatError: a scene breaks the format (nothing is written then).
    """
    import shutil

    loc, exists, legacy = _write_target(out, force=force, append=append)
    where = str(loc)
    if append:
        scenes = list(scenes)
    appended = scenes  # what an append to an existing memory adds
    if legacy is not None:
        old = MemoryStore(legacy)
        new_scenes = list(scenes)
        appended = new_scenes
        if append:
            if check_append is not None:
                check_append(old, new_scenes)
            new_ids = {s.scene_id for s in new_scenes}
            kept = (s for s in old.iter_scenes() if s.scene_id not in new_ids)
            meta, scenes = old.meta, [*kept, *new_scenes]
        else:
            scenes = new_scenes
    if not exists:
        try:
            DbStore.create(loc, meta, scenes, progress=progress).close()
        except MemoryExistsError:
            if not append:  # another process created it between our check and our link
                raise FileExistsError(f"--out {where}: another process created a memory here first.") from None
        else:
            if legacy is not None:
                with suppress(OSError):
                    (legacy / INDEX_NAME).unlink()
                shutil.rmtree(legacy / "scenes", ignore_errors=True)
                logger.info("moved the folder memory at %s to %s", legacy, where)
            return where
    with DbStore.open(loc) as store:
        if append:
            seq = list(appended)
            if check_append is not None:
                check_append(store, seq)
            store.save_many(seq, progress=progress)
        else:
            store.save_many(scenes, progress=progress, replace_all=True, meta=meta)
    return where


def _postgres_has_memory(url: str) -> bool:
    """Whether the PostgreSQL location holds a FRAME memory (its schema has a ``schema_version`` table)."""
    engine = _Postgres(url)
    conn = engine.connect()
    try:
        return bool(engine.has_table(conn, "schema_version"))
    finally:
        conn.close()


def export_folder(
    store: DbStore | MemoryStore, out: str | os.PathLike[str], *, progress: bool = False
) -> Path:
    """Write a memory as a JSON + safetensors folder (the portable format that :class:`MemoryStore` and old code
    read). The folder is built beside ``out`` under a temporary name and renamed into place, so ``out`` holds a
    complete export or nothing. ``out`` must not exist, or be an empty folder."""
    import shutil
    import tempfile

    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise _fail(str(out), "", "exists and is not an empty folder",
                    "choose a new folder for the export (nothing is overwritten)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        dest = MemoryStore.create(tmp, store.meta)
        dest.save_many(store.iter_scenes(progress=progress))
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
        os.chmod(out, 0o777 & ~_umask())
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


__all__ = [
    "DB_NAME",
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "DbStore",
    "MemoryBusyError",
    "MemoryExistsError",
    "SceneReader",
    "check_store",
    "check_write_target",
    "create_store",
    "describe_store",
    "export_folder",
    "import_folder",
    "is_memory",
    "is_postgres_location",
    "location_key",
    "memory_content_hash",
    "memory_location",
    "open_reader",
    "open_store",
    "write_scenes",
]
