"""The results table of a sweep: one Parquet file, one row per cell, kept as cells finish.

Each finished cell is written at once as its own part file in ``<table>.parts/`` (written
to a temporary name, then renamed: a reader never sees half a file), so a crash or Ctrl-C
loses at most the cells in flight. :meth:`ResultsTable.consolidate` merges the parts into
the table — written whole to a temporary file and renamed over the old one — and only then
deletes them; a crash between the two leaves rows twice, which reading drops (a cell's
latest row wins). :func:`read_results` reads the table and any parts left over. The
parameters' names are kept in the Parquet schema's metadata (:data:`PARAMETERS_KEY`), so a
table tells its parameters from its metrics.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from cbopt.errors import SweepError
from cbopt.sweep.problem import Metric

PART_SUFFIX = ".parts"
PARAMETERS_KEY = b"cbopt.sweep.parameters"


class ResultsTable:
    """The table at ``path`` (``.parquet``) and its folder of part files."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.parts = self.path.with_name(self.path.name + PART_SUFFIX)

    def part_files(self) -> list[Path]:
        """The finished cells not yet consolidated, oldest first."""
        if not self.parts.is_dir():
            return []
        return sorted(self.parts.glob("*.parquet"), key=lambda p: (p.stat().st_mtime_ns, p.name))

    def write_row(self, row: Mapping[str, Metric], parameters: Sequence[str]) -> Path:
        """Write one cell's row, whose ``parameters`` are named, as a part file (atomically);
        return its path."""
        self.parts.mkdir(parents=True, exist_ok=True)
        path = self.parts / f"{row['cell_id']}.parquet"
        table = pa.Table.from_pylist([dict(row)])
        metadata = {PARAMETERS_KEY: json.dumps(list(parameters)).encode()}
        _write_atomically(table.replace_schema_metadata(metadata), path)
        return path

    def arrow(self) -> pa.Table | None:
        """The table and its parts as one Arrow table (each cell's latest row), or ``None``
        when there is nothing yet."""
        files = ([self.path] if self.path.is_file() else []) + self.part_files()
        if not files:
            return None
        try:
            tables = [pq.read_table(f) for f in files]
        except (OSError, pa.ArrowException) as exc:
            raise SweepError(f"cannot read the results table {self.path}: {exc}") from exc
        merged = pa.concat_tables(tables, promote_options="permissive")
        if "cell_id" not in merged.column_names:
            raise SweepError(f"{self.path} is no sweep results table (no cell_id column)")
        names: dict[str, None] = {}
        for table in tables:
            names.update(
                dict.fromkeys(json.loads((table.schema.metadata or {}).get(PARAMETERS_KEY, b"[]")))
            )
        merged = merged.replace_schema_metadata({PARAMETERS_KEY: json.dumps(list(names)).encode()})
        ids = merged.column("cell_id").to_pylist()
        latest = {cell: i for i, cell in enumerate(ids)}
        keep = sorted(latest.values())
        return merged if len(keep) == len(ids) else merged.take(keep)

    def done(self) -> dict[str, str | None]:
        """Cell id → its recorded error (``None`` for a cell that succeeded)."""
        table = self.arrow()
        if table is None:
            return {}
        errors = table.column("error").to_pylist() if "error" in table.column_names else None
        ids = table.column("cell_id").to_pylist()
        return dict(zip(ids, errors or [None] * len(ids), strict=True))

    def problems(self) -> set[str]:
        """The problems whose cells the table holds."""
        table = self.arrow()
        return set() if table is None else set(table.column("problem").to_pylist())

    def consolidate(self) -> int:
        """Merge the part files into the table (atomically), delete them; return the number
        of rows the table now has."""
        parts = self.part_files()
        table = self.arrow()
        if table is None:
            return 0
        if parts or not self.path.is_file():
            _write_atomically(table, self.path)
            for part in parts:
                part.unlink()
        if self.parts.is_dir() and not any(self.parts.iterdir()):
            self.parts.rmdir()
        return table.num_rows


def read_results(path: str | Path) -> pd.DataFrame:
    """A sweep's results as a DataFrame (the table and any part files left by a run that
    was stopped), one row per cell; ``attrs["parameters"]`` names the parameters."""
    table = ResultsTable(path).arrow()
    if table is None:
        raise SweepError(f"no sweep results at {path}")
    frame = table.to_pandas()
    frame.attrs["parameters"] = json.loads(table.schema.metadata[PARAMETERS_KEY])
    return frame


def _write_atomically(table: pa.Table, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
