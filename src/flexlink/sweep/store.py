"""The sweep's output directory: manifest, chunk files, final table.

Layout::

    OUT/manifest.json                 spec hash, spec, number of cases, versions
    OUT/parts/part-<first>-<last>.parquet   one file per finished chunk
    OUT/results.parquet               one row per case, sorted by case_index
    OUT/summary.json, OUT/summary.md

Chunk files are written to a temporary name, flushed to disk and renamed, so a sweep
killed at any moment leaves only whole chunk files; leftovers of an interrupted write
are removed on the next start. The manifest pins the spec hash: a directory holding
another spec's results is refused instead of being mixed up.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from flexlink.sweep.spec import PARAMETERS, SweepSpec

MANIFEST = "manifest.json"
RESULTS = "results.parquet"
PARTS = "parts"
IDENTITY = (
    ("case_index", pa.int64()),
    ("case_id", pa.string()),
    ("grid_index", pa.int64()),
    ("draw_index", pa.int64()),
)
_ARROW = {float: pa.float64(), int: pa.int64(), bool: pa.bool_(), str: pa.string()}


def results_schema(spec: SweepSpec, metrics: tuple[str, ...]) -> pa.Schema:
    """Columns: identity, the spec's parameters, metrics, ``ok`` and ``error``."""
    fields = [pa.field(name, kind, nullable=False) for name, kind in IDENTITY]
    fields += [pa.field(name, _ARROW[PARAMETERS[name].kind], nullable=False) for name in spec.columns]
    fields += [pa.field(name, pa.float64()) for name in metrics]
    fields += [pa.field("ok", pa.bool_(), nullable=False), pa.field("error", pa.string())]
    return pa.schema(fields)


def _atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


class SweepStore:
    """Reads and writes one sweep's directory."""

    def __init__(self, out_dir: str | Path, spec: SweepSpec, schema: pa.Schema) -> None:
        self.out_dir = Path(out_dir)
        self.spec = spec
        self.schema = schema
        self.parts_dir = self.out_dir / PARTS

    # -- opening
    def open(self, resume: bool, manifest: dict[str, object]) -> bool:
        """Create the directory, or check that it holds this spec's sweep. Returns True if it did."""
        path = self.out_dir / MANIFEST
        if path.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise ValueError(
                    f"{path}: unreadable sweep manifest ({exc}); delete {self.out_dir} or pick another --out"
                ) from exc
            if old.get("spec_hash") != self.spec.spec_hash:
                raise ValueError(
                    f"{self.out_dir} holds the results of another sweep spec (hash {old.get('spec_hash')}, "
                    f"this spec {self.spec.spec_hash}); pick another --out or delete that directory"
                )
            self.parts_dir.mkdir(exist_ok=True)
            for tmp in self.parts_dir.glob(".*.tmp"):
                tmp.unlink()
            return True
        if resume:
            raise ValueError(f"--resume: {self.out_dir} holds no sweep to resume (no {MANIFEST}); run without --resume")
        if self.out_dir.exists() and any(self.out_dir.iterdir()):
            raise ValueError(f"{self.out_dir} exists and is not a sweep directory; pick another --out")
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        text = json.dumps(manifest, indent=2, sort_keys=True)
        _atomic_write(path, lambda tmp: tmp.write_text(text + "\n", encoding="utf-8"))
        return False

    # -- chunks
    def part_files(self) -> list[Path]:
        return sorted(self.parts_dir.glob("part-*.parquet"))

    def finished(self) -> pa.Table:
        """All rows in chunk files (a corrupt file is removed: its cases are recomputed)."""
        tables = []
        for path in self.part_files():
            try:
                table = pq.read_table(path)
            except (OSError, pa.ArrowException):
                path.unlink()
                continue
            if not table.schema.equals(self.schema):
                raise ValueError(f"{path} has another column layout than this spec's; delete {self.out_dir} to restart")
            tables.append(table)
        return pa.concat_tables(tables) if tables else self.schema.empty_table()

    def write_part(self, rows: list[dict[str, object]]) -> Path:
        table = pa.Table.from_pylist(rows, schema=self.schema)
        first, last = min(r["case_index"] for r in rows), max(r["case_index"] for r in rows)
        path = self.parts_dir / f"part-{first:09d}-{last:09d}.parquet"
        _atomic_write(path, lambda tmp: pq.write_table(table, tmp))
        return path

    # -- final table
    def write_results(self, table: pa.Table, n_cases: int) -> pa.Table:
        """Sort by case index, check there is exactly one row per case, write ``results.parquet``."""
        table = table.sort_by("case_index")
        index = table.column("case_index").to_numpy()
        if index.size != n_cases or not np.array_equal(index, np.arange(n_cases)):
            raise RuntimeError(f"{self.out_dir}: chunk files hold {index.size} rows for {n_cases} cases")
        _atomic_write(self.out_dir / RESULTS, lambda tmp: pq.write_table(table, tmp))
        return table

    def write_text(self, name: str, text: str) -> Path:
        path = self.out_dir / name
        _atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
        return path


def load_results(out_dir: str | Path) -> pa.Table:
    """The final table of a finished sweep (``OUT/results.parquet``)."""
    path = Path(out_dir) / RESULTS
    if not path.exists():
        raise ValueError(f"{path} does not exist: the sweep in {out_dir} has not finished (run it again to resume)")
    return pq.read_table(path)
