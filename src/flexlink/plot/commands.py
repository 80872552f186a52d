"""``flexlink plot LOG [--against-simulation] [--out FILE]``: draw a run or experiment log.

The log is the Arrow IPC stream ``flexlink run --log`` writes (``flexlink.runtime.log``).
The figure (``flexlink.plot.timeseries.run_figure``) shows the set-point and motor angle,
``V_m``, ``V_p``, ``log |v_tip|`` with the DONE level, the supervisor stage, the loop's
lateness and the safety faults. ``--against-simulation`` overlays ``flexlink.simulate`` of
the same controller (``--controller``, default the paper's) on the rig model ``--model``
with the set-points read back from the log's ``reference_rad`` column.
"""

from __future__ import annotations

import argparse
from pathlib import Path

REQUIRED_COLUMNS = ("t_s", "reference_rad", "theta_m_rad", "V_m", "V_p", "v_tip_m_s", "stage")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", metavar="LOG", help="experiment log written by `flexlink run --log` (Arrow IPC)")
    parser.add_argument(
        "--against-simulation",
        action="store_true",
        help="overlay the simulated response of the same controller and set-points",
    )
    parser.add_argument("--controller", default=None, help="controller file for the simulation (default: the paper's)")
    parser.add_argument("--model", default="paper", help="rig model for the simulation: model file or 'paper'")
    parser.add_argument("--out", default=None, help="PNG file to write (default: LOG with the suffix .png)")


def _out_path(log: Path, out: str | None) -> Path:
    path = Path(out) if out is not None else log.with_suffix(".png")
    if path.is_dir():
        raise ValueError(f"--out {path} is a directory: give a file name such as {path / 'run.png'}")
    if path.suffix.lower() != ".png":
        raise ValueError(f"--out {path}: the figure is a PNG, give a file name ending in .png")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"--out {path}: {parent} is a file, not a directory")
    return path


def read_log_columns(path: Path) -> tuple[dict, dict[str, str]]:
    """The log's columns as numpy arrays and its metadata; one-line errors for what is not a log."""
    import pyarrow as pa

    from flexlink.runtime.log import read_log_table

    if not path.is_file():
        raise ValueError(f"LOG {path}: no such file")
    try:
        table = read_log_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise ValueError(f"LOG {path}: not an experiment log (Arrow IPC stream) ({exc})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in table.column_names]
    if missing:
        raise ValueError(f"LOG {path}: missing column(s) {missing}; expected a log of `flexlink run --log`")
    if table.num_rows < 2:
        raise ValueError(f"LOG {path}: has {table.num_rows} row(s), nothing to draw")
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    return cols, meta


def log_trace(cols: dict, name: str = "log"):
    """A ``Trace`` of the log's columns."""
    from flexlink.plot.timeseries import Trace

    return Trace(
        name=name,
        t_s=cols["t_s"],
        reference_rad=cols["reference_rad"],
        theta_m_rad=cols["theta_m_rad"],
        V_m_V=cols["V_m"],
        V_p_V=cols["V_p"],
        v_tip_m_s=cols["v_tip_m_s"],
        stage=cols["stage"],
        v_tip_valid=cols.get("v_tip_valid"),
        lateness_s=cols.get("lateness_s"),
        fault=cols.get("fault"),
    )


def setpoints_from_reference(t_s, reference_rad) -> list[tuple[float, float]]:
    """``[(time from the log's start [s], angle [rad]), ...]``: where the logged set-point changes."""
    import numpy as np

    t = np.asarray(t_s, dtype=float)
    r = np.asarray(reference_rad, dtype=float)
    changes = np.flatnonzero(r[1:] != r[:-1]) + 1
    return [(0.0, float(r[0]))] + [(float(t[k] - t[0]), float(r[k])) for k in changes]


def _controller(path: str | None):
    """The controller's parameters: ``--controller`` or the paper's."""
    if path is None:
        from flexlink.control.paper import paper_controller_parameters

        return paper_controller_parameters()
    from flexlink.config.controller_file import load_controller_parameters

    return load_controller_parameters(path)


def simulate_log(cols: dict, meta: dict[str, str], controller_path: str | None, model: str):
    """``flexlink.simulate`` of the logged run: same controller, set-points and duration; times on the log's."""
    import dataclasses

    import numpy as np

    from flexlink.config.model_file import plant_from_model, resolve_model
    from flexlink.control.controller import TwoStageController
    from flexlink.sim.simulator import simulate

    params = _controller(controller_path)
    t = np.asarray(cols["t_s"], dtype=float)
    ts_log = float(meta["flexlink.sample_time_s"]) if "flexlink.sample_time_s" in meta else float(np.median(np.diff(t)))
    if not np.isclose(ts_log, params.sample_time_s, rtol=1e-6):
        raise ValueError(
            f"the log was sampled every {ts_log:g} s but the controller runs at {params.sample_time_s:g} s: "
            "give the run's controller with --controller"
        )
    ident, extras = resolve_model(model)
    plant = plant_from_model(ident, extras)
    duration = float(t[-1] - t[0]) + params.sample_time_s
    result = simulate(plant, TwoStageController(params), setpoints_from_reference(t, cols["reference_rad"]), duration)
    n = min(result.t.size, t.size)
    shifted = {f.name: getattr(result, f.name) for f in dataclasses.fields(result)}
    shifted["t"] = result.t + t[0]
    for name, value in shifted.items():
        if isinstance(value, np.ndarray) and value.shape[:1] == result.t.shape:
            shifted[name] = value[:n]
    return type(result)(**shifted), params


def run(args: argparse.Namespace) -> int:
    """``flexlink plot``: read the log, optionally simulate it, draw and save the figure."""
    log_path = Path(args.log)
    out = _out_path(log_path, args.out)
    cols, meta = read_log_columns(log_path)
    overlay = None
    done = _controller(args.controller).switching.done_v_tip_m_s
    note = ""
    if args.against_simulation:
        from flexlink.plot.timeseries import trace_from_result

        result, _ = simulate_log(cols, meta, args.controller, args.model)
        overlay = trace_from_result(result, "simulation")
        source = args.controller or "the paper's controller"
        note = f"; simulation: {source} on model {args.model}"
        print(f"flexlink plot: simulating {source} on model {args.model} with the logged set-points")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flexlink.plot.timeseries import run_figure

    rig = meta.get("flexlink.rig", "rig")
    fig = run_figure(plt, log_trace(cols), f"{log_path.name}: {rig}{note}", done, overlay)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(f"flexlink plot: {len(cols['t_s'])} samples of {log_path} -> {out}")
    return 0
