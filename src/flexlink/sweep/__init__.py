"""Parameter sweeps: TOML spec -> cases -> local or Dask execution -> Parquet table and summary.

Names are imported on first use, so that ``flexlink sweep --help`` (and the CLI's
other commands) do not pay for pyarrow and the simulator.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Case": "cases",
    "expand_cases": "cases",
    "METRICS": "evaluate",
    "evaluate_chunk": "evaluate",
    "DaskExecutor": "runner",
    "LocalExecutor": "runner",
    "SerialExecutor": "runner",
    "SweepIncomplete": "runner",
    "SweepReport": "runner",
    "run_sweep": "runner",
    "PARAMETERS": "parameters",
    "SpecError": "spec",
    "SweepSpec": "spec",
    "load_spec": "spec",
    "parse_spec": "spec",
    "SweepBase": "base",
    "load_base": "base",
    "load_results": "store",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'flexlink.sweep' has no attribute {name!r}")
    return getattr(importlib.import_module(f"flexlink.sweep.{_EXPORTS[name]}"), name)
