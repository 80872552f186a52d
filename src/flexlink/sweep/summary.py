"""Per-metric statistics and the failure list of a finished sweep (``summary.json`` / ``.md``).

Statistics are over the cases where a metric is finite; ``n_nan`` counts the others
(a run that never switched has ``switch_time_s = nan``, one that never settled has
``settling_time_s = nan``). Failed cases are listed with their error and left out of
the statistics.
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa

from flexlink.sweep.spec import SweepSpec

QUANTILES = (("p05", 5.0), ("median", 50.0), ("p95", 95.0))


def metric_statistics(values: np.ndarray) -> dict[str, float | int | None]:
    finite = values[np.isfinite(values)]
    stats: dict[str, float | int | None] = {"n": int(finite.size), "n_nan": int(values.size - finite.size)}
    if finite.size == 0:
        return stats | {k: None for k in ("mean", "std", "min", *(q for q, _ in QUANTILES), "max")}
    stats |= {"mean": float(np.mean(finite)), "std": float(np.std(finite)), "min": float(np.min(finite))}
    stats |= {name: float(np.percentile(finite, q)) for name, q in QUANTILES}
    stats["max"] = float(np.max(finite))
    return stats


def summarize(table: pa.Table, spec: SweepSpec, metrics: tuple[str, ...]) -> dict[str, object]:
    """JSON-ready summary of the results table (deterministic: no wall times)."""
    ok = table.column("ok").to_numpy(zero_copy_only=False)
    failures = [
        {"case_id": cid, "error": err}
        for cid, err, good in zip(
            table.column("case_id").to_pylist(), table.column("error").to_pylist(), ok.tolist(), strict=True
        )
        if not good
    ]
    stats = {
        name: metric_statistics(table.column(name).to_numpy(zero_copy_only=False).astype(float)[ok]) for name in metrics
    }
    return {
        "name": spec.name,
        "description": spec.description,
        "spec_hash": spec.spec_hash,
        "seed": spec.seed,
        "simulator": spec.simulator,
        "n_cases": table.num_rows,
        "n_ok": int(ok.sum()),
        "n_failed": len(failures),
        "grid": {name: list(values) for name, values in spec.grid},
        "random": {name: dist.as_json() for name, dist in spec.random},
        "draws_per_grid_point": spec.draws,
        "metrics": stats,
        "failures": failures,
    }


def _fmt(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return "0" if value == 0 else f"{value:.4g}" if math.isfinite(value) else str(value)
    return str(value)


def summary_markdown(summary: dict[str, object], max_failures: int = 50) -> str:
    lines = [f"# Sweep `{summary['name']}`", ""]
    if summary["description"]:
        lines += [str(summary["description"]), ""]
    lines += [
        f"- spec hash `{summary['spec_hash']}`, seed {summary['seed']}, {summary['simulator']} simulator",
        f"- {summary['n_cases']} cases: {summary['n_ok']} ok, {summary['n_failed']} failed",
    ]
    for name, values in summary["grid"].items():  # type: ignore[union-attr]
        lines.append(f"- grid `{name}`: {', '.join(_fmt(v) for v in values)}")
    for name, dist in summary["random"].items():  # type: ignore[union-attr]
        args = ", ".join(_fmt(a) for a in dist["args"])
        lines.append(f"- random `{name}`: {dist['dist']}({args}), {summary['draws_per_grid_point']} per grid point")
    cols = ("n", "n_nan", "mean", "std", "min", "p05", "median", "p95", "max")
    lines += ["", "## Metrics (cases that ran)", "", "| metric | " + " | ".join(cols) + " |"]
    lines.append("|---" * (len(cols) + 1) + "|")
    for name, stats in summary["metrics"].items():  # type: ignore[union-attr]
        lines.append(f"| {name} | " + " | ".join(_fmt(stats[c]) for c in cols) + " |")
    failures = summary["failures"]
    lines += ["", f"## Failures ({len(failures)})", ""]  # type: ignore[arg-type]
    if not failures:
        lines.append("none")
    for item in failures[:max_failures]:  # type: ignore[index]
        lines.append(f"- `{item['case_id']}`: {(item['error'].splitlines() or [''])[0]}")
    if len(failures) > max_failures:  # type: ignore[arg-type]
        lines.append(f"- ... and {len(failures) - max_failures} more (summary.json lists all)")  # type: ignore[arg-type]
    return "\n".join(lines) + "\n"
