"""Crash-consistent row stores of a sweep: one row per run, found again on a re-run.

Every row has a ``key`` (:func:`analysis.sweep.tasks.run_key`): the hash of the resolved
scenario, the stack and the row format. A store answers which keys are done, takes new
rows, and gives back the rows of a set of keys. Two stores share that protocol
(:class:`RowStore`):

* :class:`ParquetStore` (the robustness study's ``runs.parquet``): new rows go to a
  journal of small Parquet *parts* (``runs.parquet.parts/part-*.parquet``), each
  written to a temporary name, flushed to disk (fsync) and renamed, so that a part is
  on disk whole or not at all. :meth:`ParquetStore.consolidate` writes ``runs.parquet``
  the same way, then deletes the parts it merged. A reader takes ``runs.parquet`` and
  every part, one row per key (a crash between the two steps leaves a row twice, read
  once). A kill loses at most the rows not yet flushed (the engine flushes at least
  every ``flush_s`` seconds, and at once on a Ctrl-C).
* :class:`JsonRowStore` (the stability map's ``runs/<key>.json``): one JSON file per
  row, written atomically as it arrives.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from planar_sim.runner import write_atomic

__all__ = ["JsonRowStore", "ParquetStore", "RowStore"]


class RowStore(Protocol):
    """What the engine needs of a store (see the module docstring)."""

    def prepare(self) -> None:
        """Create the folders; remove temporary files a kill left behind."""

    def done_keys(self, keys: set[str]) -> set[str]:
        """The keys of ``keys`` that already have a row."""

    def write(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Take new rows (each with a ``key``); they may be buffered until :meth:`flush`."""

    def flush(self) -> None:
        """Put every buffered row on disk, crash-consistently."""


def _fsync_write(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


class JsonRowStore:
    """One JSON file per row, ``DIR/<key>.json`` (written atomically, fsynced).

    Parameters
    ----------
    directory : path
        The folder of the rows (``OUT/runs`` for the stability map).
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.dir = Path(directory)

    def prepare(self) -> None:
        """Create the folder; remove the temporary files of an interrupted write."""
        self.dir.mkdir(parents=True, exist_ok=True)
        for stale in self.dir.glob(".*.tmp"):
            stale.unlink(missing_ok=True)

    def read(self, key: str) -> dict[str, Any] | None:
        """The row of ``key``, or None when it is missing or torn."""
        path = self.dir / f"{key}.json"
        try:
            row = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None
        return row if isinstance(row, dict) and row.get("key") == key else None

    def done_keys(self, keys: set[str]) -> set[str]:
        """The keys of ``keys`` with a readable row file."""
        if not self.dir.is_dir():
            return set()
        return {p.stem for p in self.dir.glob("*.json")
                if p.stem in keys and self.read(p.stem) is not None}

    def write_one(self, row: Mapping[str, Any]) -> Path:
        """Write one row now; return its file."""
        data = (json.dumps(dict(row), allow_nan=True) + "\n").encode()
        return write_atomic(self.dir / f"{row['key']}.json", lambda p: _fsync_write(p, data))

    def write(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write each row now (nothing is buffered)."""
        for row in rows:
            self.write_one(row)

    def flush(self) -> None:
        """Nothing to do: rows are written as they arrive."""

    def rows(self, keys: Iterable[str]) -> list[dict[str, Any]]:
        """The rows of ``keys`` that exist, in the order of ``keys``."""
        out = []
        for k in keys:
            row = self.read(k)
            if row is not None:
                out.append(row)
        return out


class ParquetStore:
    """``OUT/<name>`` with a journal of Parquet parts (see the module docstring).

    Parameters
    ----------
    path : path
        The consolidated table (``OUT/runs.parquet``).
    dtypes : mapping
        Column -> pandas dtype, in column order; every part has this schema.
    """

    def __init__(self, path: str | os.PathLike[str], dtypes: Mapping[str, str]) -> None:
        self.path = Path(path)
        self.parts_dir = self.path.with_name(self.path.name + ".parts")
        self.dtypes = dict(dtypes)
        self.columns = list(self.dtypes)
        self._buffer: list[dict[str, Any]] = []
        self.n_parts_written = 0

    # --- writing ----------------------------------------------------------------------

    def prepare(self) -> None:
        """Create the journal folder; remove temporary files of an interrupted write."""
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        for stale in [*self.parts_dir.glob(".*.tmp"), *self.path.parent.glob(
                f".{self.path.name}.*.tmp")]:
            stale.unlink(missing_ok=True)

    def frame(self, rows: Sequence[Mapping[str, Any]]) -> Any:
        """Rows as a DataFrame with the store's columns and dtypes."""
        import pandas as pd

        df = pd.DataFrame([{c: r.get(c) for c in self.columns} for r in rows],
                          columns=self.columns)
        return df.astype(self.dtypes)

    def write(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Buffer rows; :meth:`flush` puts them on disk."""
        self._buffer.extend(dict(r) for r in rows)

    @property
    def buffered(self) -> int:
        """Rows taken but not yet on disk."""
        return len(self._buffer)

    def flush(self) -> None:
        """Write the buffered rows as one new part (temporary name, fsync, rename)."""
        if not self._buffer:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(self.frame(self._buffer), preserve_index=False)
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{uuid.uuid4().hex[:8]}.parquet"

        def write(p: Path) -> None:
            with open(p, "wb") as f:
                pq.write_table(table, f)
                f.flush()
                os.fsync(f.fileno())

        write_atomic(self.parts_dir / name, write)
        self.n_parts_written += 1
        self._buffer.clear()

    # --- reading ----------------------------------------------------------------------

    def _files(self) -> list[Path]:
        files = [self.path] if self.path.is_file() else []
        if self.parts_dir.is_dir():
            files += sorted(self.parts_dir.glob("part-*.parquet"))
        return files

    def read_all(self) -> tuple[Any, list[Path]]:
        """Every row on disk, one per key (the first seen), and the files read."""
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq

        frames, used = [], []
        for f in self._files():
            try:
                t = pq.read_table(f)
            except (OSError, pa.ArrowInvalid):
                continue  # not ours or unreadable: ignored (never deleted)
            if "key" not in t.column_names:
                continue
            df = t.to_pandas()
            for c in self.columns:
                if c not in df.columns:
                    df[c] = None
            frames.append(df[self.columns].astype(self.dtypes))
            used.append(f)
        if not frames:
            return self.frame([]), used
        df = pd.concat(frames, ignore_index=True)
        return df.drop_duplicates("key", keep="first").reset_index(drop=True), used

    def done_keys(self, keys: set[str]) -> set[str]:
        """The keys of ``keys`` with a row on disk."""
        df, _ = self.read_all()
        return set(df["key"].dropna().astype(str)) & keys

    def consolidate(self, keys: Sequence[str]) -> Any:
        """Write the rows of ``keys`` (in that order) to the table; delete merged parts.

        Returns
        -------
        pandas.DataFrame
            The table written.
        """
        self.flush()
        df, used = self.read_all()
        order = {k: i for i, k in enumerate(keys)}
        df = df[df["key"].isin(order)]
        df = df.iloc[df["key"].map(order).argsort(kind="stable")].reset_index(drop=True)

        def write(p: Path) -> None:
            with open(p, "wb") as f:
                df.to_parquet(f, index=False, engine="pyarrow")
                f.flush()
                os.fsync(f.fileno())

        write_atomic(self.path, write)
        for f in used:
            if f != self.path:
                f.unlink(missing_ok=True)
        return df
