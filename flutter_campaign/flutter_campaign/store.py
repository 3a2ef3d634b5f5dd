"""The results directory: one Parquet part file per finished chunk, and a manifest.

Layout of a results directory::

    part-000001-<digest>.parquet   rows of one finished chunk (ROW_SCHEMA)
    part-000002-<digest>.parquet
    ...
    _manifest.json                 campaign, point set, simulator, parts and row counts
    .lock                          held (flock) by the process that writes

Parquet readers that take a directory (``pyarrow.parquet.read_table(DIR)``, Dask, DuckDB)
skip names starting with ``_`` or ``.``, so they read exactly the rows: the manifest, the
lock and a temporary file are all named so.

Only the process that holds the lock writes, and it writes a part as a temporary file that
it renames into place once complete (``os.replace``: atomic on POSIX) and syncs the
directory. So a crash at any moment leaves only complete part files, plus at most a
temporary file that the next :meth:`ResultStore.open` removes: the chunks in flight are
lost, nothing else. The part files are the truth; the manifest is rewritten (atomically too)
after each part and rebuilt from the parts on open, so a crash between the two loses
nothing either.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import pyarrow as pa
import pyarrow.parquet as pq

from .errors import ResultsError
from .rows import ROW_SCHEMA

__all__ = ["MANIFEST", "ResultStore", "StoreIdentity", "read_results"]

#: File name of the manifest in a results directory.
MANIFEST = "_manifest.json"
_FORMAT = 1
_LOCK = ".lock"
_TMP_SUFFIX = ".tmp"


@dataclass(frozen=True)
class StoreIdentity:
    """What a results directory holds rows of.

    Attributes
    ----------
    campaign : str
        Campaign name.
    point_set : str
        :attr:`~flutter_campaign.spec.Expansion.point_set` of the campaign's points.
    total : int
        Number of points of the campaign.
    simulator : str
        :data:`~flutter_campaign.simulate.SIMULATOR`.
    """

    campaign: str
    point_set: str
    total: int
    simulator: str


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write(path: Path, write: Any) -> None:
    """``write(tmp_path)``, fsync, rename to ``path``, fsync the directory."""
    tmp = path.with_name(f".{path.name}{_TMP_SUFFIX}")
    write(tmp)
    with tmp.open("rb") as f:
        os.fsync(f.fileno())
    tmp.replace(path)
    _fsync_dir(path.parent)


class ResultStore:
    """Append-only store of result rows in ``directory`` (see the module docstring).

    Use as a context manager, or :meth:`open` / :meth:`close`.

    Parameters
    ----------
    directory : str or Path
        The results directory (created if missing).
    """

    def __init__(self, directory: str | Path) -> None:
        self._dir = Path(directory)
        self._lock: IO[str] | None = None
        self._parts: dict[str, int] = {}  # file name -> rows
        self._ids: set[str] = set()
        self._manifest: dict[str, Any] = {}

    # -- resource protocol --------------------------------------------------------------------
    def open(self) -> ResultStore:
        """Lock the directory, remove stale temporary files and read the part files.

        Raises
        ------
        ResultsError
            If another process holds the directory, or a part file is unreadable or holds
            an id that another part holds too.
        """
        if self._lock is not None:
            raise ResultsError(f"{self._dir}: store is already open")
        self._dir.mkdir(parents=True, exist_ok=True)
        lock = (self._dir / _LOCK).open("w")
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            lock.close()
            raise ResultsError(
                f"{self._dir}: another campaign process is writing here (the directory is locked)"
            ) from exc
        self._lock = lock
        try:
            for tmp in self._dir.glob(f".*{_TMP_SUFFIX}"):
                tmp.unlink()  # a write that a crash interrupted: its chunk was not recorded
            self._scan()
            self._manifest = self._read_manifest()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Release the lock (idempotent)."""
        if self._lock is not None:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def __enter__(self) -> ResultStore:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _require_open(self) -> None:
        if self._lock is None:
            raise ResultsError(f"{self._dir}: store is not open")

    # -- reading ------------------------------------------------------------------------------
    def _part_files(self) -> list[Path]:
        return sorted(self._dir.glob("part-*.parquet"))

    def _scan(self) -> None:
        self._parts, self._ids = {}, set()
        for path in self._part_files():
            try:
                ids = pq.read_table(path, columns=["id"]).column("id").to_pylist()
            except (OSError, pa.ArrowException) as exc:
                raise ResultsError(f"{path}: unreadable part file: {exc}") from exc
            dup = self._ids.intersection(ids)
            if dup or len(set(ids)) != len(ids):
                raise ResultsError(f"{path}: holds ids already written ({sorted(dup)[:3]} ...)")
            self._ids.update(ids)
            self._parts[path.name] = len(ids)

    def _read_manifest(self) -> dict[str, Any]:
        path = self._dir / MANIFEST
        if not path.exists():
            return {}
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{path}: unreadable manifest: {exc}") from exc
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ResultsError(f"{path}: not a manifest of format {_FORMAT}")
        return data

    @property
    def directory(self) -> Path:
        """The results directory."""
        return self._dir

    @property
    def identity(self) -> StoreIdentity | None:
        """What the directory was written for (``None`` if nothing yet)."""
        m = self._manifest
        if not m:
            return None
        return StoreIdentity(m["campaign"], m["point_set"], int(m["total"]), m["simulator"])

    def done_ids(self) -> frozenset[str]:
        """Ids of every row written."""
        self._require_open()
        return frozenset(self._ids)

    @property
    def rows(self) -> int:
        """Number of rows written."""
        return len(self._ids)

    def read(self) -> pa.Table:
        """Every row written (:data:`~flutter_campaign.rows.ROW_SCHEMA`), in part order."""
        return read_results(self._dir)

    # -- writing ------------------------------------------------------------------------------
    def bind(self, identity: StoreIdentity, *, extend: bool = False) -> None:
        """Declare what this run writes; refuse a directory written for something else.

        Parameters
        ----------
        identity : StoreIdentity
            The campaign about to be written.
        extend : bool
            Accept a directory of the same campaign name with another point set (points
            added to the file); the ids already written are still skipped.

        Raises
        ------
        ResultsError
            If the directory holds rows of another simulator, another campaign, or (without
            ``extend``) another point set.
        """
        self._require_open()
        old = self.identity
        if old is not None and self._ids:
            if old.simulator != identity.simulator:
                raise ResultsError(
                    f"{self._dir}: holds rows of simulator {old.simulator!r}, not "
                    f"{identity.simulator!r}; use a new results directory"
                )
            if old.campaign != identity.campaign:
                raise ResultsError(
                    f"{self._dir}: holds campaign {old.campaign!r}, not {identity.campaign!r}; "
                    "use a new results directory"
                )
            if old.point_set != identity.point_set and not extend:
                raise ResultsError(
                    f"{self._dir}: campaign {old.campaign!r} had another set of points "
                    f"({old.point_set}, now {identity.point_set}): the file changed. Use a new "
                    "results directory, or --extend to add the new points to these rows"
                )
        self._manifest = {
            "format": _FORMAT,
            "campaign": identity.campaign,
            "point_set": identity.point_set,
            "total": identity.total,
            "simulator": identity.simulator,
        }
        self._write_manifest()

    def write_part(self, table: pa.Table) -> Path:
        """Write the rows of one finished chunk as a new part file (atomically).

        Raises
        ------
        ResultsError
            If the store is not bound, the table does not have the row schema, or it holds an
            id already written (the engine never sends one: a bug, refused).
        """
        self._require_open()
        if not self._manifest:
            raise ResultsError("bind() the store to a campaign before writing")
        if not table.schema.equals(ROW_SCHEMA):
            raise ResultsError("part table does not have the row schema")
        ids = table.column("id").to_pylist()
        dup = self._ids.intersection(ids)
        if dup or len(set(ids)) != len(ids):
            raise ResultsError(f"refusing to write ids already written: {sorted(dup)[:3]}")
        digest = hashlib.sha256("\n".join(ids).encode()).hexdigest()[:12]
        seq = max((int(name.split("-")[1]) for name in self._parts), default=0) + 1
        path = self._dir / f"part-{seq:06d}-{digest}.parquet"
        _atomic_write(path, lambda tmp: pq.write_table(table, tmp))
        self._parts[path.name] = len(ids)
        self._ids.update(ids)
        self._write_manifest()
        return path

    def _write_manifest(self) -> None:
        self._manifest["parts"] = [{"file": k, "rows": v} for k, v in sorted(self._parts.items())]
        self._manifest["rows"] = len(self._ids)
        self._manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        text = json.dumps(self._manifest, indent=1) + "\n"

        def write(tmp: Path) -> None:
            tmp.write_text(text, encoding="utf-8")

        _atomic_write(self._dir / MANIFEST, write)


def read_results(directory: str | Path) -> pa.Table:
    """Every row of a results directory, in part order (no lock needed: parts are complete).

    ``pyarrow.parquet.read_table(directory)`` reads the same rows.
    """
    parts = sorted(Path(directory).glob("part-*.parquet"))
    tables = [pq.read_table(p, schema=ROW_SCHEMA) for p in parts]
    return pa.concat_tables(tables) if tables else ROW_SCHEMA.empty_table()
