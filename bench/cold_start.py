"""First runs after a fresh install (``bench/run.py``): an empty numba cache, then the same again.

Each command runs in a new process with ``NUMBA_CACHE_DIR`` pointing at an empty
temporary directory of its own, so the kernel is compiled as on a machine that never ran
flexlink (the Python bytecode of the installed packages exists, as after ``pip
install``); the second run of the same command finds the cache. Measured: the
process's wall time and, for the API, the first ``flexlink.simulate`` call alone.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

API_PROBE = """
import json, time
t0 = time.perf_counter()
import flexlink as fl
plant, controller = fl.paper_platform(), fl.paper_controller()
t1, c1 = time.perf_counter(), time.process_time()
fl.simulate(plant, controller, 0.5, 10.0)
t2, c2 = time.perf_counter(), time.process_time()
fl.simulate(plant, fl.paper_controller(), 0.5, 10.0)
t3 = time.perf_counter()
print(json.dumps({"import_and_build_s": t1 - t0, "first_simulate_s": t2 - t1, "first_simulate_cpu_s": c2 - c1,
                  "second_simulate_s": t3 - t2}))
"""

BATCH_PROBE = """
import json, time
import flexlink as fl
plants = [fl.paper_platform()] * 4
t0 = time.perf_counter()
fl.simulate_batch(plants, fl.paper_controller(), 0.5, 10.0, n_workers=1)
print(json.dumps({"first_simulate_batch_s": time.perf_counter() - t0}))
"""

SWEEP_SPEC = """
[sweep]
name = "cold-start"
model = "paper"
controller = "paper"
simulator = "compiled"
chunk_size = 4
[scenario]
reference_rad = 0.5
duration_s = 8.0
sample_time_s = 1e-3
[grid.plant]
coulomb_friction_N_m = [0.0, 0.02, 0.04, 0.06]
"""


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, str, str]:
    """(wall, CPU of the process and its children, stdout, stderr)."""
    t0, c0 = time.perf_counter(), _children_cpu_s()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, _children_cpu_s() - c0, proc.stdout, proc.stderr


def _flexlink() -> list[str]:
    return [sys.executable, "-m", "flexlink.cli"]


def bench_cold_start(include_robustness: bool) -> dict:
    """Wall times of each command with an empty numba cache, then with the cache it left."""
    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="flexlink-cold-") as tmp:
        root = Path(tmp)
        (root / "sweep.toml").write_text(SWEEP_SPEC)
        commands = {
            "api_simulate": [sys.executable, "-c", API_PROBE],
            "cli_simulate": [*_flexlink(), "simulate", "--model", "paper", "--out", "sim", "--no-figures"],
            "api_simulate_batch": [sys.executable, "-c", BATCH_PROBE],
            "cli_sweep": [*_flexlink(), "sweep", "sweep.toml", "--out", "sweep", "--no-progress"],
        }
        if include_robustness:
            commands["cli_robustness_quick"] = [*_flexlink(), "robustness", "--quick", "--out", "rob", "--no-progress"]
        for name, cmd in commands.items():
            env = dict(os.environ, NUMBA_CACHE_DIR=str(root / f"numba-cache-{name}"), MPLBACKEND="Agg")
            for when in ("cold", "warm"):
                if name.startswith("cli_sweep") and (root / "sweep").exists():
                    subprocess.run(["rm", "-rf", str(root / "sweep")], check=True)
                wall, cpu, stdout, stderr = _run(cmd, env, root)
                entry = {"wall_s": wall, "cpu_s": cpu}
                if name.startswith("api_"):
                    entry |= json.loads(stdout.strip().splitlines()[-1])
                notices = [line for line in stderr.splitlines() if "compiling" in line]
                entry["compile_notice"] = notices[0] if notices else None
                out[f"{name}_{when}"] = entry
    return out
