"""Experiment logs for identification: reading (CSV or Arrow run log) and validation.

CSV: a header ``t,V_m,V_p,brake,theta_m,gamma_coup,v_tip`` (any column order, extra
columns ignored, optional ``v_tip_valid``), SI units, one row per sample at a constant
sample time; ``V_m`` is the input of eq. (21): the decoupled command ``V_m^c`` of eq.
(12); ``brake`` is 0/1. Arrow: the run log of ``flexlink run`` / ``flexlink experiment``
(``flexlink.runtime.log``); its ``V_m`` is the drive voltage, and the decoupled command
is recovered as ``V_m - Gamma_coup / (n K_m)`` from the experiment's metadata.

``check_log(data, kind)`` raises a one-line ``ValueError`` naming the file and the
problem: a NaN row, a non-uniform time column, the brake in the wrong state, no
excitation, a clipped (saturated) signal, the tip outside the vibrometer's window.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

CSV_COLUMNS = ("t", "V_m", "V_p", "brake", "theta_m", "gamma_coup", "v_tip")
_ARROW_COLUMNS = {
    "t": "t_s",
    "V_m": "V_m",
    "V_p": "V_p",
    "brake": "brake",
    "theta_m": "theta_m_rad",
    "gamma_coup": "gamma_coup_N_m",
    "v_tip": "v_tip_m_s",
}
MIN_ROWS = 1000


@dataclass(frozen=True)
class ExperimentData:
    """One experiment's samples (SI units); ``V_m`` is the decoupled command ``V_m^c``."""

    path: str
    t: np.ndarray
    V_m: np.ndarray
    V_p: np.ndarray
    brake: np.ndarray
    theta_m: np.ndarray
    gamma_coup: np.ndarray
    v_tip: np.ndarray
    v_tip_valid: np.ndarray
    kind: str | None = None
    band_hz: tuple[float, float] | None = None

    @property
    def sample_time_s(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def n(self) -> int:
        return int(self.t.size)

    def slice(self, start: int, stop: int) -> ExperimentData:
        """Rows ``start:stop`` (time kept)."""
        cut = {
            name: getattr(self, name)[start:stop]
            for name in ("t", "V_m", "V_p", "brake", "theta_m", "gamma_coup", "v_tip", "v_tip_valid")
        }
        return replace(self, **cut)


def _fail(path: str, problem: str) -> ValueError:
    return ValueError(f"{path}: {problem}")


def _read_csv(path: str) -> ExperimentData:
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip()
    names = [h.strip() for h in header.split(",")]
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        raise _fail(path, f"missing column(s) {', '.join(missing)}: the header must contain {','.join(CSV_COLUMNS)}")
    try:
        table = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, invalid_raise=True, ndmin=2)
    except ValueError as exc:
        raise _fail(path, f"unreadable CSV row ({exc}); every row needs {len(names)} numbers") from None
    if table.shape[1] != len(names):
        raise _fail(path, f"rows have {table.shape[1]} fields, the header {len(names)}")
    col = {name: table[:, i] for i, name in enumerate(names)}
    valid = col["v_tip_valid"] != 0 if "v_tip_valid" in col else np.ones(table.shape[0], bool)
    return ExperimentData(
        path,
        col["t"],
        col["V_m"],
        col["V_p"],
        col["brake"],
        col["theta_m"],
        col["gamma_coup"],
        col["v_tip"],
        valid,
    )


def _read_arrow(path: str) -> ExperimentData:
    try:
        from flexlink.runtime.log import read_log_table
    except ImportError:
        raise _fail(path, "reading an Arrow run log needs pyarrow: pip install pyarrow (or give a CSV log)") from None

    try:
        table = read_log_table(path)
    except Exception as exc:  # pyarrow raises several types for a file that is no Arrow stream
        raise _fail(path, f"not a CSV file nor an Arrow run log ({type(exc).__name__}: {exc})") from None
    have = set(table.column_names)
    missing = [a for a in _ARROW_COLUMNS.values() if a not in have]
    if missing:
        raise _fail(path, f"missing column(s) {', '.join(missing)} of a flexlink run log")
    col = {k: table.column(a).to_numpy().astype(float) for k, a in _ARROW_COLUMNS.items()}
    if "fault" in have:
        fault = table.column("fault").to_numpy()
        if np.any(fault != 0):
            k = int(np.argmax(fault != 0))
            raise _fail(
                path, f"the run hit safety fault {int(fault[k])} at t = {col['t'][k]:.3f} s; repeat the experiment"
            )
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    kind = band = None
    if "flexlink.experiment.kind" in meta:
        kind = ast.literal_eval(meta["flexlink.experiment.kind"])
        band = tuple(ast.literal_eval(meta["flexlink.experiment.band_hz"]))
        decoupling = float(ast.literal_eval(meta["flexlink.experiment.decoupling_V_per_N_m"]))
        if kind == "motor":
            col["V_m"] = col["V_m"] - decoupling * col["gamma_coup"]
    valid = table.column("v_tip_valid").to_numpy() if "v_tip_valid" in have else np.ones(table.num_rows, bool)
    return ExperimentData(
        path,
        col["t"],
        col["V_m"],
        col["V_p"],
        col["brake"],
        col["theta_m"],
        col["gamma_coup"],
        col["v_tip"],
        np.asarray(valid, bool),
        kind,
        band,
    )


def read_experiment_log(path: str | Path) -> ExperimentData:
    """Read a CSV or Arrow experiment log (module docstring); errors name the file."""
    p = str(path)
    if not Path(p).is_file():
        raise FileNotFoundError(f"{p}: no such log file")
    with open(p, "rb") as fh:
        head = fh.read(64)
    is_csv = p.lower().endswith(".csv") or head.lstrip().startswith(b"t,") or head[:1].isalpha()
    return _read_csv(p) if is_csv else _read_arrow(p)


def _clipped_fraction(x: np.ndarray) -> float:
    peak = float(np.max(np.abs(x)))
    if peak == 0:
        return 0.0
    return float(np.mean(np.abs(x) >= peak * (1 - 1e-9)))


def check_log(data: ExperimentData, kind: str) -> ExperimentData:
    """Validate ``data`` as a ``kind`` (``motor`` or ``piezo``) experiment; returns it (module docstring)."""
    path = data.path
    if data.n < MIN_ROWS:
        raise _fail(path, f"only {data.n} rows; an identification experiment needs at least {MIN_ROWS}")
    if data.kind is not None and data.kind != kind:
        raise _fail(path, f"this is a {data.kind} experiment, given as the {kind} log")
    used = ("t", "V_m", "theta_m", "gamma_coup", "brake") if kind == "motor" else ("t", "V_p", "v_tip", "brake")
    for name in used:
        bad = ~np.isfinite(getattr(data, name))
        if np.any(bad):
            k = int(np.argmax(bad))
            raise _fail(path, f"row {k + 2} (and {int(bad.sum()) - 1} more) has a NaN or missing {name}")
    dt = np.diff(data.t)
    ts = float(np.median(dt))
    if not ts > 0:
        raise _fail(path, "the time column t does not increase")
    off = np.abs(dt - ts) > 1e-3 * ts
    if np.any(off):
        k = int(np.argmax(off))
        raise _fail(
            path,
            f"non-uniform time: t[{k + 1}] - t[{k}] = {dt[k]:.6g} s, the sample time is {ts:.6g} s "
            f"({int(off.sum())} irregular steps); resample or repeat the experiment",
        )
    brake_on = data.brake != 0
    if kind == "motor" and np.any(brake_on):
        raise _fail(path, f"the brake is on in {int(brake_on.sum())} rows: a motor experiment runs with the brake off")
    if kind == "piezo" and not np.all(brake_on):
        raise _fail(
            path, f"the brake is off in {int((~brake_on).sum())} rows: a piezo experiment needs the motor braked"
        )
    u_name, outputs = ("V_m", ("theta_m", "gamma_coup")) if kind == "motor" else ("V_p", ("v_tip",))
    u = getattr(data, u_name)
    if np.std(u) < 1e-9 * max(1.0, float(np.max(np.abs(u)))) or np.std(u) == 0:
        raise _fail(path, f"no excitation: {u_name} is constant; run `flexlink experiment --kind {kind}`")
    for name in (u_name, *outputs):
        frac = _clipped_fraction(getattr(data, name))
        if frac > 0.005:
            raise _fail(
                path,
                f"{name} sits at its extreme value in {100 * frac:.1f} % of the samples (clipped or saturated): "
                "lower the excitation amplitude",
            )
    if kind == "motor" and np.std(data.theta_m) < 1e-9:
        raise _fail(path, "theta_m does not move: the motor is stuck or not powered")
    if kind == "piezo":
        lost = ~data.v_tip_valid
        if np.mean(lost) > 0.02:
            raise _fail(
                path,
                f"the tip left the vibrometer's window in {100 * np.mean(lost):.1f} % of the samples: "
                "lower the excitation amplitude",
            )
    return data


def write_csv(data: ExperimentData, path: str | Path) -> None:
    """Write ``data`` in the CSV format of the module docstring (``V_m`` = the decoupled command)."""
    table = np.column_stack(
        [data.t, data.V_m, data.V_p, data.brake, data.theta_m, data.gamma_coup, data.v_tip, data.v_tip_valid]
    )
    header = ",".join((*CSV_COLUMNS, "v_tip_valid"))
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.17g")
