"""The run ledger: one SQLite file per run, committed chunk by chunk.

Schema (``schema_version`` 1)
-----------------------------
``meta(key TEXT PRIMARY KEY, value TEXT)`` with the keys

=====================  ==================================================================
``schema_version``     ``"1"``
``definition``         the study definition as text (JSON with sorted keys for mappings)
``definition_sha256``  SHA-256 of ``definition``
``seed``               the study seed (JSON: an integer or ``null``)
``input_names``        JSON list of the input names
``output_names``       JSON list of the output names
``versions``           JSON object: uqcat, numpy, scipy, chaospy, SALib, joblib versions
``created_utc``        ISO 8601 time the ledger was created
=====================  ==================================================================

and whatever a caller adds with :func:`annotate_ledger` (a study stores its nominal outputs
and its wall time there), as text.

``trials(idx INTEGER PRIMARY KEY, inputs TEXT NOT NULL, outputs TEXT, status TEXT NOT NULL,
error TEXT, wall_s REAL)``: ``inputs`` and ``outputs`` are JSON lists of floats (written with
Python's shortest round-trip repr, so values read back are bit-identical); ``outputs`` is NULL
for a failed trial; ``status`` is ``"ok"`` or ``"failed"``; ``error`` the reason of a failure.

Only the parent process writes. The file is in WAL mode with ``synchronous=NORMAL``: a
committed chunk survives the death of the process (even SIGKILL); only a power loss may lose
the last transactions.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from typing import Any

import numpy as np

from uqcat.uq._results import ResultMixin

__all__ = [
    "SCHEMA_VERSION",
    "Ledger",
    "LedgerData",
    "LedgerMismatchError",
    "LedgerReadError",
    "check_ledger_file",
    "definition_text",
    "package_versions",
    "read_ledger",
    "redefine_ledger",
]

SCHEMA_VERSION = 1
_PACKAGES = ("uqcat", "numpy", "scipy", "chaospy", "SALib", "joblib")


class LedgerMismatchError(ValueError):
    """A ledger belongs to another study definition, seed, set of names or uqcat version."""


class LedgerReadError(ValueError):
    """A file that is not a readable uqcat ledger.

    Corrupted, empty or not SQLite; the message names it. Such a file is never written to.
    """


def _unreadable(path: str, reason: object) -> LedgerReadError:
    return LedgerReadError(f"{path}: not a readable uqcat ledger ({reason}); it is left "
                           "untouched: move it away to start again")


def package_versions() -> dict[str, str]:
    """Installed versions of uqcat and its numerical dependencies (importlib.metadata)."""
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            if name == "uqcat":
                from uqcat import __version__

                out[name] = __version__
            else:
                out[name] = "not installed"
    return out


def definition_text(definition: str | Mapping[str, Any] | None) -> str:
    """Canonical text of a study definition (mappings as JSON with sorted keys)."""
    if definition is None:
        return ""
    if isinstance(definition, str):
        return definition
    return json.dumps(definition, sort_keys=True, separators=(",", ":"), default=str)


@dataclass
class LedgerData(ResultMixin):
    """The trials of a ledger as arrays (only the trials present, sorted by index).

    Attributes
    ----------
    indices : ndarray of int, shape (k,)
        Trial indices.
    X : ndarray, shape (k, n_inputs)
        Inputs.
    Y : ndarray, shape (k, n_outputs)
        Outputs, NaN rows for failed trials.
    status : ndarray of str, shape (k,)
        ``"ok"`` or ``"failed"``.
    errors : dict[int, str]
        Trial index -> reason of failure.
    wall_s : ndarray, shape (k,)
        Wall time per trial, seconds.
    input_names, output_names : tuple of str
    metadata : dict
        The ``meta`` table (definition, seed, versions, ...), JSON values decoded.
    """

    indices: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    status: np.ndarray
    errors: dict[int, str]
    wall_s: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_trials(self) -> int:
        """Number of trials recorded."""
        return int(self.indices.size)


def _connect(path: str | os.PathLike[str]) -> sqlite3.Connection:
    con = sqlite3.connect(os.fspath(path), timeout=60.0, isolation_level=None)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=NORMAL")
    con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
    con.execute(
        "CREATE TABLE IF NOT EXISTS trials (idx INTEGER PRIMARY KEY, inputs TEXT NOT NULL, "
        "outputs TEXT, status TEXT NOT NULL, error TEXT, wall_s REAL)"
    )
    return con


def _read_meta(con: sqlite3.Connection) -> dict[str, str]:
    return dict(con.execute("SELECT key, value FROM meta").fetchall())


def _decode_meta(raw: Mapping[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if key in ("seed", "input_names", "output_names", "versions"):
            out[key] = json.loads(value)
        else:
            out[key] = value
    return out


class Ledger:
    """An open run ledger (see the module docstring for the schema).

    Parameters
    ----------
    path : path-like
        The SQLite file; created if missing.
    definition : str or mapping, optional
        The study definition; its SHA-256 is compared with the one stored.
    seed : int, optional
        The study seed; compared with the one stored.
    input_names, output_names : sequence of str
        Compared with the ones stored.
    force : bool
        Open a ledger written by another uqcat version or for another definition, seed or set
        of names anyway (the stored metadata are kept).

    Raises
    ------
    LedgerMismatchError
        If the stored metadata differ and ``force`` is false.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        definition: str | Mapping[str, Any] | None = None,
        seed: int | None = None,
        input_names: Sequence[str],
        output_names: Sequence[str],
        force: bool = False,
    ) -> None:
        self.path = os.fspath(path)
        self.input_names = tuple(str(n) for n in input_names)
        self.output_names = tuple(str(n) for n in output_names)
        text = definition_text(definition)
        wanted = {
            "schema_version": str(SCHEMA_VERSION),
            "definition": text,
            "definition_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
            "seed": json.dumps(None if seed is None else int(seed)),
            "input_names": json.dumps(list(self.input_names)),
            "output_names": json.dumps(list(self.output_names)),
            "versions": json.dumps(package_versions(), sort_keys=True),
        }
        if os.path.exists(self.path):
            check_ledger_file(self.path)
        try:
            self._con = _connect(self.path)
        except sqlite3.DatabaseError as exc:
            raise _unreadable(self.path, exc) from None
        stored = _read_meta(self._con)
        if not stored:
            wanted["created_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
            with self._transaction():
                self._con.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                                      sorted(wanted.items()))
        else:
            problems = self._mismatches(stored, wanted)
            if problems and not force:
                self._con.close()
                raise LedgerMismatchError(
                    f"ledger {self.path} does not belong to this run: " + "; ".join(problems)
                )
        self.metadata = _decode_meta(_read_meta(self._con))

    @staticmethod
    def _mismatches(stored: Mapping[str, str], wanted: Mapping[str, str]) -> list[str]:
        problems = []
        if stored.get("schema_version") != wanted["schema_version"]:
            problems.append(f"schema version {stored.get('schema_version')} != "
                            f"{wanted['schema_version']}")
        old = json.loads(stored.get("versions", "{}")).get("uqcat")
        new = json.loads(wanted["versions"])["uqcat"]
        if old != new:
            problems.append(f"written by uqcat {old}, this is uqcat {new}")
        if stored.get("definition_sha256") != wanted["definition_sha256"]:
            problems.append("the study definition differs (SHA-256 "
                            f"{str(stored.get('definition_sha256'))[:12]}... != "
                            f"{wanted['definition_sha256'][:12]}...)")
        for key in ("seed", "input_names", "output_names"):
            if stored.get(key) != wanted[key]:
                problems.append(f"{key} {stored.get(key)} != {wanted[key]}")
        return problems

    # -- context and transactions ---------------------------------------------------------
    def _transaction(self) -> Any:
        con = self._con

        class _Tx:
            def __enter__(self) -> None:
                con.execute("BEGIN IMMEDIATE")

            def __exit__(self, exc_type: Any, *exc: Any) -> None:
                con.execute("ROLLBACK" if exc_type else "COMMIT")

        return _Tx()

    def __enter__(self) -> Ledger:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection (idempotent).

        The file leaves WAL mode on the way out (when no other connection holds it), so a
        finished ledger is one self-contained file and later read-only readers leave no
        ``-wal`` / ``-shm`` files beside it.
        """
        try:
            self._con.execute("PRAGMA journal_mode=DELETE")
        except sqlite3.ProgrammingError:  # already closed
            return
        except sqlite3.OperationalError:  # another connection is using it: stay in WAL
            pass
        self._con.close()

    # -- writing and reading ------------------------------------------------------------
    def commit(
        self,
        indices: np.ndarray,
        X: np.ndarray,
        Y: np.ndarray,
        status: Sequence[str],
        errors: Mapping[int, str],
        wall_s: np.ndarray,
    ) -> None:
        """Write finished trials in one transaction (replacing rows with the same index).

        ``X (k, n_inputs)``, ``Y (k, n_outputs)``, ``status (k,)``, ``wall_s (k,)`` are the rows
        of trials ``indices (k,)``; ``errors`` maps a trial index to its reason.
        """
        rows = []
        for j, i in enumerate(np.asarray(indices, dtype=int).tolist()):
            ok = status[j] == "ok"
            rows.append((
                i,
                json.dumps(np.asarray(X[j], dtype=float).tolist()),
                json.dumps(np.asarray(Y[j], dtype=float).tolist(), allow_nan=False) if ok
                else None,
                str(status[j]),
                errors.get(i),
                float(wall_s[j]),
            ))
        with self._transaction():
            self._con.executemany(
                "INSERT OR REPLACE INTO trials (idx, inputs, outputs, status, error, wall_s) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                rows,
            )

    def done_indices(self) -> np.ndarray:
        """Sorted indices of the trials already in the ledger."""
        rows = self._con.execute("SELECT idx FROM trials ORDER BY idx").fetchall()
        return np.array([r[0] for r in rows], dtype=int)

    def forget_failed(self) -> int:
        """Delete the failed trials, so that a resumed run evaluates them again.

        Returns the number of trials forgotten.
        """
        with self._con:
            cur = self._con.execute("DELETE FROM trials WHERE status != 'ok'")
        return int(cur.rowcount)

    def n_trials(self) -> int:
        """Number of trials in the ledger."""
        return int(self._con.execute("SELECT COUNT(*) FROM trials").fetchone()[0])

    def load(self) -> LedgerData:
        """All trials of the ledger as arrays (see :class:`LedgerData`)."""
        return _load(self._con, self.input_names, self.output_names, self.metadata)


def _load(con: sqlite3.Connection, input_names: tuple[str, ...], output_names: tuple[str, ...],
          meta: dict[str, Any]) -> LedgerData:
    rows = con.execute(
        "SELECT idx, inputs, outputs, status, error, wall_s FROM trials ORDER BY idx"
    ).fetchall()
    k, d, m = len(rows), len(input_names), len(output_names)
    indices = np.empty(k, dtype=int)
    X = np.empty((k, d))
    Y = np.full((k, m), np.nan)
    status = np.empty(k, dtype="<U7")
    wall = np.empty(k)
    errors: dict[int, str] = {}
    for j, (i, xin, yout, st, err, w) in enumerate(rows):
        indices[j] = i
        X[j] = json.loads(xin)
        if yout is not None:
            Y[j] = json.loads(yout)
        status[j] = st
        wall[j] = np.nan if w is None else w
        if err is not None:
            errors[int(i)] = err
    return LedgerData(indices=indices, X=X, Y=Y, status=status, errors=errors, wall_s=wall,
                      input_names=input_names, output_names=output_names, metadata=dict(meta))


#: The ``meta`` keys a ledger writes itself; :func:`annotate_ledger` refuses them.
RESERVED_KEYS = frozenset({"schema_version", "definition", "definition_sha256", "seed",
                           "input_names", "output_names", "versions", "created_utc"})


def annotate_ledger(path: str | os.PathLike[str], key: str, value: str) -> None:
    """Store (or replace) an extra ``meta`` entry of an existing ledger.

    ``value`` is text (JSON, say); :func:`read_ledger` returns it unchanged in
    ``metadata[key]``. The keys of :data:`RESERVED_KEYS` describe the run and cannot be
    changed this way.
    """
    path = os.fspath(path)
    if key in RESERVED_KEYS:
        raise ValueError(f"{key!r} is written by the ledger itself and cannot be annotated")
    if not isinstance(value, str):
        raise TypeError(f"value must be text, got {type(value).__name__}")
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    con = sqlite3.connect(path, timeout=60.0)
    try:
        has_meta = con.execute(
            "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'meta'").fetchone()
        if not has_meta or not _read_meta(con):
            raise ValueError(f"{path} is not a uqcat ledger (no metadata)")
        with con:
            con.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, value))
    finally:
        con.close()


def redefine_ledger(path: str | os.PathLike[str], definition: str | Mapping[str, Any]) -> None:
    """Replace the study definition (and its SHA-256) of an existing ledger.

    For a run whose definition changed in a way its recorded trials do not depend on (more
    trials of the same random design, say); the caller decides that. The trials stay.
    """
    path = os.fspath(path)
    check_ledger_file(path)
    text = definition_text(definition)
    con = sqlite3.connect(path, timeout=60.0)
    try:
        with con:
            con.executemany("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", [
                ("definition", text),
                ("definition_sha256", hashlib.sha256(text.encode("utf-8")).hexdigest())])
    finally:
        con.close()


def check_ledger_file(path: str | os.PathLike[str]) -> None:
    """Raise :class:`LedgerReadError` unless ``path`` is an SQLite file with uqcat's tables.

    An existing file that fails this is not opened for writing: an empty file, another kind
    of file or a damaged database is left as it is, for its owner to look at.
    """
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise _unreadable(path, exc.strerror) from None
    if size == 0:
        raise _unreadable(path, "the file is empty")
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=60.0)
        try:
            tables = {r[0] for r in con.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not {"meta", "trials"} <= tables:
                raise _unreadable(path, "no meta and trials tables")
            con.execute("PRAGMA quick_check").fetchall()
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise _unreadable(path, exc) from None


def read_ledger(path: str | os.PathLike[str]) -> LedgerData:
    """Read a ledger back into arrays and metadata, without checking it against a run.

    Reports can be rebuilt from this alone: it holds the design, the outputs, the status and
    errors of every finished trial, the study definition, the seed and the versions.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    LedgerReadError
        If the file is not a readable uqcat ledger (the message names it).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=60.0)
        try:
            meta = _decode_meta(_read_meta(con))
            if not meta:
                raise _unreadable(path, "no metadata")
            return _load(con, tuple(meta["input_names"]), tuple(meta["output_names"]), meta)
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise _unreadable(path, exc) from None
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise _unreadable(path, f"damaged metadata or trials: {exc!r}") from None
