"""Chunked execution of a sweep on a local process pool or a Dask cluster, with resume.

Block diagram::

    spec -> expand_cases -> (skip cases already in OUT/parts) -> chunks
         -> executor.run(evaluate_chunk, chunks)      (local processes | Dask workers)
         -> one Parquet file per finished chunk        (written here, by the client)
         -> results.parquet + summary.json / summary.md

Every case is computed from its own parameters only (random draws are fixed at
expansion, ``flexlink.sweep.cases``), so the table does not depend on the executor,
the number of workers, the chunk size or how often the sweep was interrupted.

A case that raises is a result (its row has ``ok = false`` and the error). A chunk
that fails in the executor (a worker killed, a module missing on a Dask worker) is
not: its cases stay unfinished, the other chunks are saved, and ``SweepIncomplete``
says so; running the sweep again computes only what is missing.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Protocol

import numpy as np
import pyarrow as pa

from flexlink.sweep.cases import Case, expand_cases
from flexlink.sweep.evaluate import EVALUATORS, METRICS, Row
from flexlink.sweep.spec import SweepSpec
from flexlink.sweep.store import RESULTS, SweepStore, results_schema
from flexlink.sweep.summary import summarize, summary_markdown

ProgressCallback = Callable[[int, int], None]
"""``progress(cases_finished, cases_total)``, called at start and after every saved chunk."""
ChunkFunction = Callable[[Sequence[Case]], list[Row]]
ChunkOutcome = tuple[int, list[Row] | BaseException]


class SweepIncomplete(RuntimeError):
    """Some chunks failed in the executor; finished chunks are saved and the sweep can be resumed."""


class Executor(Protocol):
    description: str

    def run(self, fn: ChunkFunction, chunks: Sequence[Sequence[Case]]) -> Iterator[ChunkOutcome]:
        """Yield ``(chunk position, rows or the executor's exception)`` as chunks complete."""
        ...


@dataclass(frozen=True)
class SerialExecutor:
    """In this process, one chunk after the other (debugging, ``--workers 1``)."""

    description: str = "serial (this process)"

    def run(self, fn: ChunkFunction, chunks: Sequence[Sequence[Case]]) -> Iterator[ChunkOutcome]:
        for pos, chunk in enumerate(chunks):
            try:
                rows = fn(chunk)
            except Exception as exc:  # as a pool would report it
                yield pos, exc
                continue
            yield pos, rows


def _exit_with_parent(parent_pid: int) -> None:
    """Pool-worker initializer: leave when the sweep process is gone (e.g. killed with SIGKILL)."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


@dataclass(frozen=True)
class LocalExecutor:
    """``concurrent.futures.ProcessPoolExecutor`` with ``n_workers`` processes."""

    n_workers: int = 2

    @property
    def description(self) -> str:
        return f"local ({self.n_workers} processes)"

    def run(self, fn: ChunkFunction, chunks: Sequence[Sequence[Case]]) -> Iterator[ChunkOutcome]:
        if not chunks:
            return
        pool = ProcessPoolExecutor(max_workers=self.n_workers, initializer=_exit_with_parent, initargs=(os.getpid(),))
        try:
            pending = {pool.submit(fn, chunk): pos for pos, chunk in enumerate(chunks)}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    pos = pending.pop(future)
                    exc = future.exception()
                    yield pos, exc if exc is not None else future.result()
        except BaseException:  # interrupted or closed early: do not wait for running chunks
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


@dataclass(frozen=True)
class DaskExecutor:
    """A Dask distributed cluster: ``dask.distributed.Client(address)``; workers need flexlink installed."""

    address: str
    timeout_s: float = 10.0

    @property
    def description(self) -> str:
        return f"dask ({self.address})"

    def run(self, fn: ChunkFunction, chunks: Sequence[Sequence[Case]]) -> Iterator[ChunkOutcome]:
        if not chunks:
            return
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise ValueError(
                "--scheduler needs Dask: pip install 'flexlink[dask]' (or leave out --scheduler to use local processes)"
            ) from None

        try:
            client = Client(self.address, timeout=f"{self.timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"--scheduler {self.address}: cannot reach the Dask scheduler ({exc})") from exc
        futures = []
        try:
            futures = [client.submit(fn, chunk, pure=False) for chunk in chunks]
            position = {future.key: pos for pos, future in enumerate(futures)}
            for future in as_completed(futures, loop=client.loop):
                try:
                    yield position[future.key], future.result()
                except Exception as exc:  # the executor's failure, not a case's
                    yield position[future.key], exc
        finally:
            client.cancel([f for f in futures if not f.done()])
            client.close()


def make_executor(scheduler: str | None = None, n_workers: int = 2) -> Executor:
    """Dask when ``scheduler`` is given, else a local pool of ``n_workers`` (1: this process)."""
    if scheduler:
        return DaskExecutor(scheduler)
    if int(n_workers) != n_workers or n_workers < 1:
        raise ValueError(f"--workers must be a whole number >= 1, got {n_workers!r}")
    return SerialExecutor() if n_workers == 1 else LocalExecutor(int(n_workers))


def auto_chunk_size(n_cases: int) -> int:
    """About 100 chunks (resume granularity ~1 %), 1 to 256 cases each."""
    return max(1, min(256, math.ceil(n_cases / 100)))


@dataclass(frozen=True)
class SweepReport:
    """What one ``run_sweep`` call did."""

    out_dir: Path
    n_cases: int
    n_previously_done: int
    n_computed: int
    n_failed: int
    elapsed_s: float
    executor: str
    summary: dict[str, object]

    @property
    def results_path(self) -> Path:
        return self.out_dir / RESULTS


def _manifest(spec: SweepSpec, n_cases: int) -> dict[str, object]:
    try:
        flexlink_version = metadata.version("flexlink")
    except metadata.PackageNotFoundError:  # pragma: no cover - flexlink runs installed
        flexlink_version = "unknown"
    return {
        "format": "flexlink-sweep/1",
        "name": spec.name,
        "source": spec.source,
        "spec_hash": spec.spec_hash,
        "simulator": spec.simulator,
        "n_cases": n_cases,
        "columns": list(spec.columns),
        "spec": spec.canonical(),
        "versions": {"flexlink": flexlink_version, "numpy": np.__version__, "python": sys.version.split()[0]},
    }


def _check_finished(done: pa.Table, cases: Sequence[Case], spec: SweepSpec, out_dir: Path) -> None:
    """Finished rows must hold the parameters this spec expands to (e.g. the same random draws)."""
    index = done.column("case_index").to_numpy()
    if index.size and (index.min() < 0 or index.max() >= len(cases) or np.unique(index).size != index.size):
        raise ValueError(f"{out_dir}: chunk files hold unknown or duplicate cases; delete it to restart")
    for name in spec.columns:
        expected = [cases[i].params[name] for i in index]
        if done.column(name).to_pylist() != expected:
            raise ValueError(
                f"{out_dir}: finished cases have other values of {name} than this spec gives now "
                "(another NumPy version drawing other random numbers?); delete it or pick another --out"
            )


def _rows(chunk: Sequence[Case], results: list[Row], columns: tuple[str, ...]) -> list[Row]:
    by_index = {row["case_index"]: row for row in results}
    if sorted(by_index) != [case.index for case in chunk]:
        raise RuntimeError("evaluate_chunk returned rows for other cases than it was given")
    rows = []
    for case in chunk:
        result = by_index[case.index]
        row = case.columns(columns)
        row.update({name: result[name] for name in METRICS})
        row["ok"] = result["error"] is None
        row["error"] = result["error"]
        rows.append(row)
    return rows


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    n_workers: int = 2,
    chunk_size: int | None = None,
    resume: bool = False,
    progress: ProgressCallback | None = None,
    executor: Executor | None = None,
    evaluate: ChunkFunction | None = None,
) -> SweepReport:
    """Run (or resume) ``spec`` into ``out_dir``; see the module docstring.

    ``resume=True`` insists on an existing sweep of the same spec in ``out_dir``;
    without it an existing one of the same spec is resumed anyway, another spec's is
    refused. Raises ``SweepIncomplete`` if chunks failed in the executor.
    ``evaluate`` replaces the chunk function of ``[sweep] simulator`` (tests).
    """
    start = time.perf_counter()
    out_dir = Path(out_dir)
    size = chunk_size or spec.chunk_size or auto_chunk_size(spec.n_cases)
    if int(size) != size or size < 1:
        raise ValueError(f"--chunk-size must be a whole number >= 1, got {size!r}")
    executor = executor or make_executor(scheduler, n_workers)
    evaluate = evaluate or EVALUATORS[spec.simulator]
    cases = expand_cases(spec)
    store = SweepStore(out_dir, spec, results_schema(spec, METRICS))
    existed = store.open(resume, _manifest(spec, len(cases)))
    done = store.finished() if existed else store.schema.empty_table()
    _check_finished(done, cases, spec, out_dir)
    finished = set(done.column("case_index").to_pylist())
    todo = [case for case in cases if case.index not in finished]
    chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
    n_done = len(finished)
    if progress:
        progress(n_done, len(cases))
    errors: list[str] = []
    for pos, outcome in executor.run(evaluate, chunks):
        chunk = chunks[pos]
        if isinstance(outcome, BaseException):
            first_line = (str(outcome).splitlines() or [""])[0][:300]
            errors.append(f"cases {chunk[0].case_id}..{chunk[-1].case_id}: {type(outcome).__name__}: {first_line}")
            continue
        store.write_part(_rows(chunk, outcome, spec.columns))
        n_done += len(chunk)
        if progress:
            progress(n_done, len(cases))
    if errors:
        raise SweepIncomplete(
            f"{len(errors)} chunk(s) failed in the executor ({errors[0]}); {n_done} of {len(cases)} cases "
            f"are saved in {out_dir}: run the sweep again to compute the rest"
        )
    table = store.write_results(store.finished(), len(cases))
    summary = summarize(table, spec, METRICS)
    store.write_text("summary.json", _json(summary))
    store.write_text("summary.md", summary_markdown(summary))
    return SweepReport(
        out_dir=out_dir,
        n_cases=len(cases),
        n_previously_done=len(finished),
        n_computed=len(todo),
        n_failed=int(summary["n_failed"]),  # type: ignore[call-overload]
        elapsed_s=time.perf_counter() - start,
        executor=executor.description,
        summary=summary,
    )


def _json(summary: dict[str, object]) -> str:
    return json.dumps(summary, indent=2, allow_nan=False) + "\n"
