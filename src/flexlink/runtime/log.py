"""Append-only experiment log: an Arrow IPC stream that survives a crash up to its last flush.

Rows are buffered in preallocated numpy columns (``append`` costs a few microseconds
and allocates nothing) and written as one record batch at most every
``flush_interval_s`` (or when the buffer is full). Each flush hands the whole encoded
batch to the OS in one ``os.write``, so a process killed by SIGKILL leaves a file that
ends at a batch boundary: every flushed row is in the OS page cache and readable
(``fsync=True`` also forces it to the disk, for power loss). The stream's end marker
is written by ``close``; readers do not need it.

Read a log with ``read_log(path)`` (pandas DataFrame; tolerates a torn last batch),
or with plain pyarrow: ``pyarrow.ipc.open_stream(path).read_pandas()``. ``close`` can
attach a summary (e.g. timing statistics) to the last batch as custom metadata
``flexlink.summary`` (JSON); ``read_log_summary`` returns it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence

import numpy as np
import pyarrow as pa

SUMMARY_KEY = b"flexlink.summary"


class _Collector:
    """File-like sink that keeps what the Arrow writer produces until we write it at once."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.closed = False

    def write(self, b: bytes) -> int:
        self.data += b
        return len(b)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True

    def take(self) -> bytes:
        out = bytes(self.data)
        self.data.clear()
        return out


class ExperimentLog:
    """Append-only Arrow IPC stream of fixed-schema rows (see the module docstring)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        columns: Sequence[tuple[str, np.dtype | type]],
        flush_interval_s: float = 0.1,
        capacity: int = 4096,
        metadata: Mapping[str, str] | None = None,
        fsync: bool = False,
    ) -> None:
        if not (flush_interval_s > 0):
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s!r}")
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1 row, got {capacity!r}")
        self.path = os.fspath(path)
        self.names = [name for name, _ in columns]
        self._buffers = [np.zeros(capacity, dtype=dtype) for _, dtype in columns]
        fields = [
            pa.field(name, pa.from_numpy_dtype(buf.dtype), nullable=False)
            for name, buf in zip(self.names, self._buffers, strict=True)
        ]
        meta = {k.encode(): str(v).encode() for k, v in (metadata or {}).items()}
        self.schema = pa.schema(fields, metadata=meta or None)
        self.flush_interval_s = float(flush_interval_s)
        self.capacity = int(capacity)
        self.fsync = fsync
        self.rows_buffered = 0
        self.rows_written = 0
        self.flushes = 0
        self._last_flush_s: float | None = None
        self._sink = _Collector()
        self._writer = pa.ipc.new_stream(pa.PythonFile(self._sink, mode="w"), self.schema)
        # the file appears under its name with its schema (and an empty batch) already in it
        partial = self.path + ".partial"
        self._fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._write_batch(0, None)
        os.replace(partial, self.path)

    @property
    def closed(self) -> bool:
        return self._fd < 0

    def append(self, row: Sequence[float | int | bool]) -> None:
        """One row, values in column order; flushes first if the buffer is full."""
        if self.rows_buffered == self.capacity:
            self.flush()
        i = self.rows_buffered
        for buf, value in zip(self._buffers, row, strict=True):
            buf[i] = value
        self.rows_buffered = i + 1

    def maybe_flush(self, now_s: float) -> bool:
        """Flush if ``flush_interval_s`` has passed since the last flush (``now_s`` in any clock)."""
        if self._last_flush_s is None:
            self._last_flush_s = now_s
            return False
        if now_s - self._last_flush_s < self.flush_interval_s - 1e-9:
            return False
        self._last_flush_s = now_s
        self.flush()
        return True

    def flush(self, summary: Mapping[str, object] | None = None) -> None:
        """Write the buffered rows (and ``summary`` as batch metadata) to the file."""
        if self.rows_buffered or summary is not None:
            self._write_batch(self.rows_buffered, summary)
            self.rows_written += self.rows_buffered
            self.rows_buffered = 0

    def close(self, summary: Mapping[str, object] | None = None) -> None:
        """Flush, attach ``summary`` to the last batch, write the end-of-stream marker, close."""
        if self.closed:
            return
        self.flush(summary)
        self._writer.close()
        self._write_pending()
        os.close(self._fd)
        self._fd = -1

    def _write_batch(self, n: int, summary: Mapping[str, object] | None) -> None:
        arrays = [pa.array(buf[:n]) for buf in self._buffers]
        batch = pa.record_batch(arrays, schema=self.schema)
        meta = {SUMMARY_KEY: json.dumps(summary).encode()} if summary is not None else None
        self._writer.write_batch(batch, custom_metadata=meta)
        self._write_pending()
        self.flushes += 1

    def _write_pending(self) -> None:
        data = self._sink.take()
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        if self.fsync:
            os.fsync(self._fd)

    def __enter__(self) -> ExperimentLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _batches(path: str | os.PathLike[str]) -> tuple[pa.Schema, list[tuple[pa.RecordBatch, object]]]:
    """Every complete batch of the stream at ``path``; a torn tail (crash mid-write) is dropped."""
    with pa.OSFile(os.fspath(path), "rb") as source:
        reader = pa.ipc.open_stream(source)
        out = []
        while True:
            try:
                out.append(reader.read_next_batch_with_custom_metadata())
            except StopIteration:
                break
            except (OSError, pa.ArrowInvalid):
                break
        return reader.schema, out


def read_log_table(path: str | os.PathLike[str]) -> pa.Table:
    """The log as an Arrow table (every complete batch)."""
    schema, batches = _batches(path)
    return pa.Table.from_batches([b for b, _ in batches], schema=schema)


def read_log(path: str | os.PathLike[str]):  # -> pandas.DataFrame (pandas imported lazily)
    """The log as a pandas DataFrame (every complete batch; readable after a crash)."""
    return read_log_table(path).to_pandas()


def read_log_summary(path: str | os.PathLike[str]) -> dict | None:
    """The summary ``close`` attached, or ``None`` (e.g. the run was killed)."""
    _, batches = _batches(path)
    for _, meta in reversed(batches):
        if meta is not None and SUMMARY_KEY in meta:
            return json.loads(meta[SUMMARY_KEY])
    return None
